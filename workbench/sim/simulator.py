"""Closed-loop simulation of one scenario with one controller.

The controller is sampled every ``sample_time`` with zero-order hold; its torques pass through
the physical limits (torques >= 0, motor within its speed and battery-charge limit) and a
first-order lag (docs/modelling.md: one time constant, the slowest actuator's) before they reach the
plant.

The nominal path is the car's own path until the driver starts braking (the simulator keeps
the reference path states on the car, course matched: psi_ref + beta_ref = psi + beta); from
then on the reference model continues it. The deviation so measures what braking does to the
line the car was on. (Integrating the reference from t = 0 instead, the car's yaw lag in the
steering ramp alone, 0.014 rad of heading in the paper's turn, drifts it off that path by
0.4 m/s before any braking, swamping the effect of the controllers.)

What the controller knows at each sample (state, steer angle, friction, the supervisor's
references) comes from an :class:`~workbench.sim.information.InformationChain`: by default the
truth; with sensors and the Vehicle State Estimator when the run's information condition says
so. The road (:class:`~workbench.sim.scenarios.Road`) gives each wheel its own friction.

How a run ends is its ``status``: ``"ok"`` (its duration or the stop speed reached),
``"spin-out"`` (the side slip or the heading error beyond its limit: an outcome of the car
under its controller, judged like any other result) or ``"failed"`` (the run could not be
carried out: a non-finite or exploding state, a controller that raises or returns non-finite
torques); ``reason`` says what and when, and what was logged until then is kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd
from pydantic import Field

from controllers.base import Command, ControlContext, Controller
from controllers.brake_ecu import EcuState, abs_active
from controllers.vse import VSETuning
from models.build import CarModel
from models.layout import Input, State
from models.parameters import load_brakes, load_sensors
from models.vehicle import free_rolling_state
from workbench.sim.brake_loop import BrakeLoop, brake_loop
from workbench.sim.closed_loop import OUTPUTS, ClosedLoop, Sim, closed_loop
from workbench.sim.driver import PathFollower
from workbench.sim.fmu_plant import FmuPlantLoop, PlantFmu
from workbench.sim.information import INFO_COLUMNS, Information, InformationChain, Knowledge
from workbench.sim.scenarios import Driver, Strict, road_vector
from workbench.sim.sensors import MEASURED

COMMANDED = [f"{name}_cmd" for name in Input.names()]
COLUMNS = ["t", *Sim.names(), *OUTPUTS, *COMMANDED, "decel_cmd", "solve_time_us", "iterations"]
COLUMNS += INFO_COLUMNS
# the brake system's layer (NaN where it does not run): the brake ECU's state and E_blend_out
BRAKE_COLUMNS = [*(f"ecu_{name}" for name in EcuState.names()), "E_blend_out"]
COLUMNS += BRAKE_COLUMNS
COL = {name: i for i, name in enumerate(COLUMNS)}
_OUT = {name: i for i, name in enumerate(OUTPUTS)}
# the measured IMU signals the brake ECU reads from the bus, in the chain's log of a sample
_IMU = [MEASURED.index(name) for name in ("a_x", "a_y", "r")]


# the paper's section 2.1 "first order filter that matches the slowest actuator dynamics": its
# time constant is not given; 0.1 s (ASSUMED, an EHB's pressure build, the slowest actuator)
PAPER_ACTUATOR_TAU_S = 0.1


class SimulationSettings(Strict):
    """Sample rates, actuator lag, and the limits that end a run."""

    controller_rate_hz: float = Field(default=100.0, ge=1.0, le=2000.0)
    plant_step_s: float = Field(default=0.001, gt=0.0, le=0.001)
    # null (the default): the brake system's own layer (actuators per kind, the brake ECU;
    # docs/brakes.md); a number: the paper's reading, one first-order lag [s] for the five
    # torques and no local controllers (studies/paper.yaml: 0.1)
    actuator_tau_s: float | None = Field(default=None, gt=0.0, le=2.0)
    # with the brake system's layer: anti-lock braking on, and what the motor does under it
    anti_lock: bool = True
    regen_under_abs: Literal["blend_out", "modulate"] = "blend_out"
    max_sideslip_deg: float = Field(default=20.0, gt=0.0, le=90.0)
    max_heading_error_deg: float = Field(default=60.0, gt=0.0, le=180.0)
    stop_speed: float = Field(default=1.0, ge=0.1, le=10.0)

    @property
    def sample_time(self) -> float:
        """The controller's sample time [s]."""
        return 1.0 / self.controller_rate_hz

    @property
    def local_controllers(self) -> bool:
        """Whether the brake system's own layer runs (no single actuator lag)."""
        return self.actuator_tau_s is None

    def paper_loop(self) -> SimulationSettings:
        """These settings on the paper's loop: their own actuator lag, or the paper's
        (:data:`PAPER_ACTUATOR_TAU_S`) where the brake system's layer would run."""
        if self.actuator_tau_s is not None:
            return self
        return self.model_copy(update={"actuator_tau_s": PAPER_ACTUATOR_TAU_S})


@dataclass
class RunResult:
    """One simulated run: status, reason, the time series and the controller's statuses."""

    status: str  # "ok", "spin-out" or "failed" (the module's docstring)
    reason: str
    trace: pd.DataFrame
    controller_status: list[str]
    wall_time_s: float


class Simulator:
    """Builds the closed loop once; simulates any number of (driver, controller) runs."""

    def __init__(
        self, car: CarModel, settings: SimulationSettings, plant: PlantFmu | None = None
    ) -> None:
        """``plant``: an FMU in place of the built-in plant (:mod:`workbench.sim.fmu_plant`)."""
        self.car = car
        self.settings = settings
        self.loop: ClosedLoop = closed_loop(car, settings.sample_time, settings.plant_step_s)
        self.brakes: BrakeLoop | None = None
        if settings.local_controllers:
            if plant is not None:
                raise ValueError(
                    "simulation.actuator_tau_s: a plant FMU runs with the paper's one actuator "
                    "lag; set actuator_tau_s (e.g. 0.1) to run it"
                )
            self.brakes = brake_loop(car, load_brakes(), load_sensors().omega, settings)
        self.fmu = FmuPlantLoop(plant, car, settings.sample_time) if plant else None
        # the state entries the failure test reads: every one, or what an FMU's map gives
        self.known = self.fmu.known if self.fmu else np.ones(Sim.size(), dtype=bool)
        self._truth: InformationChain | None = None

    def truth_chain(self) -> InformationChain:
        """The default information: the true state and friction, the plant's own model."""
        if self._truth is None:
            self._truth = InformationChain(
                Information(), self.car, load_sensors(), VSETuning(), self.settings.sample_time
            )
        return self._truth

    def initial_state(self, driver: Driver) -> np.ndarray:
        """The simulation state at t = 0: the driver's start (free rolling straight, or its steady
        turn), energies and path at zero."""
        s = np.zeros(Sim.size())
        s[: State.size()] = (
            free_rolling_state(self.car.vehicle, driver.speed) if driver.x0 is None else driver.x0
        )
        s[Sim.delta] = driver.steer(0.0)
        s[Sim.soc] = self.car.params.battery.soc_initial
        return s

    def _ending(self, s: np.ndarray) -> tuple[str, str] | None:
        """The status and reason that end the run at state ``s``, or None if it goes on."""
        cfg = self.settings
        if not np.isfinite(s[self.known]).all():
            return "failed", "non-finite state"
        u, v = s[Sim.u_f], s[Sim.v]
        if u <= 0 or abs(s[Sim.r]) > 5.0 or s[Sim.omega_1r : Sim.omega_2l + 1].min() < -1.0:
            return "failed", f"exploding state (u_f = {u:.3g} m/s, r = {s[Sim.r]:.3g} rad/s)"
        beta = math.degrees(math.atan2(v, u))
        heading = math.degrees(s[Sim.psi] - s[Sim.psi_ref])
        if abs(beta) > cfg.max_sideslip_deg:
            limit = cfg.max_sideslip_deg
            return "spin-out", f"spin-out: side slip {beta:.1f} deg beyond {limit} deg"
        if abs(heading) > cfg.max_heading_error_deg:
            limit = cfg.max_heading_error_deg
            return "spin-out", f"spin-out: heading error {heading:.1f} deg beyond {limit}"
        return None

    def run(
        self,
        driver: Driver,
        controller: Controller,
        observer: Callable[[list, list], None] | None = None,
        information: InformationChain | None = None,
        seed: int = 0,
    ) -> RunResult:
        """Simulate ``driver``'s scenario with ``controller``, which knows what ``information``
        hands it (default: the truth), sensor noise from ``seed``; ``observer`` sees each sample
        interval's arguments and results (what the plant's C package replays)."""
        start = time.perf_counter()
        Ts = self.settings.sample_time
        road, n = road_vector(driver.scenario), round(driver.scenario.duration / Ts)
        log = _Log(np.full((n + 1, len(COLUMNS)), np.nan))
        status, reason, last = "ok", "", n
        s, out, interval = self._plant_start(driver, road)
        ecu = None if self.brakes is None else _BrakeRun.started(self.brakes, n, seed)
        if ecu is not None:
            log.brakes(0, ecu.logged())
        chain = information or self.truth_chain()
        chain.start(n, seed, out[_OUT["mu_mean"]])
        controller.reset(ControlContext(sample_time=Ts))
        follower = driver.follower(self.car.params.vehicle.L, Ts)
        for k in range(n):
            t = k * Ts
            log.sample(k, Ts, s, out, driver.decel(t))
            known = chain.observe(k, s, out, driver.decel(t), out[_OUT["mu_mean"]],
                                  NO_FLAGS if ecu is None else ecu.flags,
                                  reported=ecu is not None)  # fmt: skip
            log.rows[k, COL[INFO_COLUMNS[0]] : COL[INFO_COLUMNS[-1]] + 1] = known.log
            command, torques, reason = _commanded(controller, t, known)
            if command is None:  # the state at k is logged; there is no command for it
                status, last = "failed", k
                break
            log.command(k, torques, command)
            chain.commanded(torques)
            applied = _applied(torques, out[_OUT["motor_limit"]])
            delta_rate = _steering_rate(driver, follower, s, t, Ts)
            # the nominal path stays on the car until the driver brakes (the interval pins it)
            pin = 1.0 if t + Ts < driver.braking_start - 1e-9 else 0.0
            if ecu is None:
                args = [s, applied, delta_rate, road, self.settings.actuator_tau_s, pin]
                results = list(interval(*args))
            else:  # the plant and the brake ECU's cycles over the sample
                args, results = ecu.interval(s, applied, delta_rate, road, pin, k, known.log[_IMU])
                log.brakes(k + 1, ecu.logged())
            s, out = results[0], results[1 if ecu is None else 2]
            if observer is not None:
                observer(args, results)
            status, reason = self._verdict(s, t + Ts)
            if reason:
                last = k + 1
                break
        if np.isnan(log.rows[last, COL["t"]]):
            log.sample(last, Ts, s, out, driver.decel(last * Ts))
        if self.fmu is not None:
            self.fmu.close()
        return RunResult(status, reason, log.trace(last), log.statuses,
                         time.perf_counter() - start)  # fmt: skip

    def _plant_start(
        self, driver: Driver, road: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, Callable[..., tuple]]:
        """The simulation state and the plant's outputs at t = 0, and the sample interval that
        advances them: the plant FMU's, else the closed loop's."""
        if self.fmu is not None:
            lag = self.settings.actuator_tau_s
            assert lag is not None  # a plant FMU runs the paper's one lag (checked at __init__)
            s, out = self.fmu.start(self.initial_state(driver), road, lag)
            return s, out, self.fmu.interval
        s = self.initial_state(driver)
        (out,) = self.loop.outputs(s, road)
        return s, out, self.loop.interval

    def _verdict(self, s: np.ndarray, t: float) -> tuple[str, str]:
        """The run's status at state ``s``, time ``t`` [s], and the reason it ends there (none
        where it goes on): failed or spun out (:meth:`_ending`), or stopped."""
        ending = self._ending(s)
        if ending:
            return ending[0], f"{ending[1]} at t = {t:.2f} s"
        if s[Sim.u_f] < self.settings.stop_speed:
            return "ok", f"stopped at t = {t:.2f} s"
        return "ok", ""


# the ABS flags of a car whose brake ECU is not simulated: none ever active
NO_FLAGS: tuple[bool, bool, bool, bool] = (False, False, False, False)


@dataclass
class _BrakeRun:
    """The brake ECU in one run: its state, its wheel-speed readings' errors [rad/s] (sample,
    cycle x wheel) and its ABS flags as the controller gets them: on the bus, one sample late."""

    loop: BrakeLoop
    b: np.ndarray
    noise: np.ndarray
    flags: tuple[bool, bool, bool, bool] = NO_FLAGS

    @classmethod
    def started(cls, loop: BrakeLoop, n: int, seed: int) -> _BrakeRun:
        """At rest for a run of ``n`` samples, its readings' errors a seeded stream of their
        own (the information chain's draws stay as they are)."""
        rng = np.random.default_rng([seed, 1])
        return cls(
            loop, loop.initial_state(), loop.noise_std * rng.standard_normal((n, 4 * loop.cycles))
        )

    def logged(self) -> np.ndarray:
        """Its state as the time series logs it."""
        return self.loop.logged(self.b)

    def interval(self, s: np.ndarray, applied: np.ndarray, delta_rate: float, road: np.ndarray,
                 pin: float, k: int, imu: np.ndarray) -> tuple[list, list]:  # fmt: skip
        """Sample ``k``'s interval of the plant and the ECU's cycles: its arguments and results
        (s_next, the ECU's state, the outputs, ...); the flags of the state it starts from go
        on the bus."""
        self.flags = abs_active(self.b)
        args = [s, self.b, applied, delta_rate, road, pin, self.noise[k], imu]
        results = list(self.loop.at(s[Sim.u_f])(*args))
        self.b = results[1]
        return args, results


@dataclass
class _Log:
    """A run's time series as it is written, one row a sample (:data:`COLUMNS`), and the
    controller's status and statistics of each command."""

    rows: np.ndarray
    statuses: list[str] = field(default_factory=list)
    stats: list[dict[str, float]] = field(default_factory=list)

    def sample(self, k: int, Ts: float, s: np.ndarray, out: np.ndarray, decel_cmd: float) -> None:
        """Sample ``k``: its time [s], the state, the plant's outputs, the driver's demand."""
        self.rows[k, COL["t"]] = k * Ts
        self.rows[k, 1 : 1 + Sim.size()] = s
        self.rows[k, 1 + Sim.size() : 1 + Sim.size() + len(OUTPUTS)] = out
        self.rows[k, COL["decel_cmd"]] = decel_cmd

    def brakes(self, k: int, logged: np.ndarray) -> None:
        """Sample ``k``'s brake ECU columns (:data:`BRAKE_COLUMNS`)."""
        self.rows[k, COL[BRAKE_COLUMNS[0]] :] = logged

    def command(self, k: int, torques: np.ndarray, command: Command) -> None:
        """Sample ``k``'s command: its torques [N m], solve time [µs], iterations, status and
        statistics."""
        self.rows[k, COL["M_fr1r_cmd"] : COL["M_rb_cmd"] + 1] = torques
        self.rows[k, COL["solve_time_us"]] = command.wall_time_ns / 1e3
        self.rows[k, COL["iterations"]] = command.iterations
        self.statuses.append(command.status)
        self.stats.append(command.stats)

    def trace(self, last: int) -> pd.DataFrame:
        """The time series up to sample ``last``: the logged columns, then the controller's
        own statistics, one column each (``stat_<name>``)."""
        trace = pd.DataFrame(self.rows[: last + 1], columns=COLUMNS)
        if any(self.stats):
            extra = pd.DataFrame(self.stats).add_prefix("stat_").reindex(range(len(trace)))
            trace = pd.concat([trace, extra], axis=1)
        return trace


def _commanded(
    controller: Controller, t: float, known: Knowledge
) -> tuple[Command | None, np.ndarray, str]:
    """The controller's command at ``t`` and its torques [N m]; no command and the reason
    where it raised or returned a torque that is not finite (a controller's bug ends its
    run, not the study)."""
    try:
        command = controller.step(t, known.z, known.reference)
        torques = np.asarray(command.torques, dtype=float).reshape(Input.size())
    except Exception as exc:
        return (
            None,
            np.zeros(Input.size()),
            (f"controller raised {type(exc).__name__} at t = {t:.2f} s: {exc}"),
        )
    if not math.isfinite(torques.sum()):
        return None, torques, f"controller returned non-finite torques {torques} at t = {t:.2f} s"
    return command, torques, ""


def _applied(torques: np.ndarray, motor_limit: float) -> np.ndarray:
    """The torques the actuators are asked for [N m]: a negative command is none (brakes and
    the motor only brake), the motor's at most its limit at this speed and state of charge."""
    applied = np.maximum(torques, 0.0)
    applied[Input.M_rb] = min(applied[Input.M_rb], motor_limit)
    return applied


def _steering_rate(
    driver: Driver, follower: PathFollower | None, s: np.ndarray, t: float, Ts: float
) -> float:
    """The driver's steering rate [rad/s] over the sample from ``t``: the scenario's open-loop
    steer, else the path follower's on the state ``s``."""
    if follower is None:
        return (driver.steer(t + Ts) - driver.steer(t)) / Ts
    speed = math.hypot(s[Sim.u_f], s[Sim.v])
    return follower.rate(s[Sim.x], s[Sim.y], s[Sim.psi], speed, s[Sim.delta])
