"""The closed loop with the brake system's own layer: the brake ECU's local controllers
(:mod:`controllers.brake_ecu`) at their own cycle and the actuators per kind
(:mod:`models.actuators`) between the blending controller's command and the wheels.

One sample period is one compiled call, as in :mod:`workbench.sim.closed_loop`: for each
brake-ECU cycle in it, the ECU reads the wheel-speed sensors (the true wheel speeds plus the
run's noise for that cycle, quantised to the sensors' resolution), the IMU signals the blending
controller's sample was handed (held over the sample, as on the bus) and the actuators' reported
torques; its set points pass the actuators' dead times and then drive their lags for the cycle's
plant steps. The brake system's discrete state (:data:`BrakeState`) travels beside the plant's:
the ECU's (:data:`controllers.brake_ecu.EcuState`), the set points still in the dead times, and
``E_blend_out`` [J], the electrical energy the blend-out cost: what the motor would have
recovered beyond its delivered torque had it kept the torque the front wheels' ABS torques
carry (twice the lower front wheel's total, up to the blending controller's motor command: what
``regen_under_abs: modulate`` delivers), at the front wheels' speed, summed over the cycles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from controllers.brake_ecu import EcuState, brake_ecu_function, initial_ecu_state
from models.actuators import DelayLine, rate_limits, time_constants
from models.build import CarModel
from models.compiled import Native
from models.integration import rk4_step
from models.layout import WHEEL_SPEEDS, Input, runtime_layout
from models.parameters import BrakeSystem, SensorSpec
from workbench.sim.closed_loop import (
    APPLIED,
    ROAD_SIZE,
    Sim,
    per_kind_functions,
    pinned,
    substeps_of,
)

if TYPE_CHECKING:  # the simulator imports this module
    from workbench.sim.simulator import SimulationSettings

# Below this forward speed [m/s] a sample is integrated with plant steps a quarter as long. A
# wheel rolling in its tyre's stable zone is a stiff state: its eigenvalue is about
# -K_x R^2 / (I_w u) (K_x the slip stiffness), -2300 1/s for a rear wheel at 4 m/s, -7900 at 1 m/s,
# and classical RK4 is stable only for h |lambda| < 2.79. At 1 ms it is stable above ~3.4 m/s;
# under ABS the wheels stay in that zone down to the stop, where 0.25 ms keeps them stable to
# 1 m/s (the stop speed). Without it the integration itself makes a traction force.
FINE_BELOW = 4.0
# the entries of the brake system's state a time series keeps (BrakeLoop.logged)
_LOGGED = np.r_[np.arange(EcuState.size()), -1]


def brake_state_layout(line: DelayLine):
    """The brake system's discrete state: the ECU's, the pending set points, E_blend_out."""
    pending = [f"pending_{j}_{k}" for j, d in enumerate(line.delays) for k in range(d)]
    return runtime_layout("BrakeState", [*EcuState.names(), *pending, "E_blend_out"])


@dataclass(frozen=True)
class BrakeLoop:
    """The compiled sample period with the brake system's layer, and what its inputs need."""

    # (s, b, M_cmd, delta_rate, road, pin, noise, imu) -> (s_next, b_next, out, ecu_calls)
    interval: Native
    fine: Native  # the same with plant steps a quarter as long (below FINE_BELOW)
    layout: Any  # the BrakeState layout (a runtime Layout)
    cycles: int  # brake-ECU cycles per sample
    noise_std: float  # the wheel-speed sensors' 1-sigma noise [rad/s]

    @staticmethod
    def logged(b: np.ndarray) -> np.ndarray:
        """What a time series keeps of the state ``b``: the ECU's, then E_blend_out."""
        return b[_LOGGED]

    def at(self, speed: float) -> Native:
        """The interval to integrate a sample from forward speed ``speed`` [m/s] with."""
        return self.fine if speed < FINE_BELOW else self.interval

    def initial_state(self) -> np.ndarray:
        """The brake system's state at t = 0: the ECU before its first cycle, nothing pending."""
        b = np.zeros(self.layout.size())
        b[: EcuState.size()] = initial_ecu_state()
        return b


def _regen_lost_W(M_set: ca.MX, M_cmd: ca.MX, sk: ca.MX, motor_power: ca.Function) -> ca.MX:
    """The motor power [W] (>= 0) the blend-out under ABS gives up: the motor torque the front
    wheels' ABS torques would have carried (twice the lower front wheel's total, friction plus
    the motor's half), up to the command, against the motor torque set."""
    motor = M_set[Input.M_rb]
    carried = ca.fmin(M_set[0], M_set[1]) + 0.5 * motor
    could = ca.fmin(M_cmd[Input.M_rb], 2.0 * carried)
    omega_front = 0.5 * (sk[Sim.omega_1r] + sk[Sim.omega_1l])
    return ca.fmax(motor_power(could, omega_front) - motor_power(motor, omega_front), 0.0)


def brake_interval_function(
    car: CarModel,
    brakes: BrakeSystem,
    wheel_sensor: SensorSpec,
    settings: SimulationSettings,
    fine: bool = False,
) -> tuple[ca.Function, DelayLine]:
    """``brake_loop_interval(s, b, M_cmd, delta_rate, road, pin, noise[4 cycles], imu[3]) ->
    (s_next, b_next, outputs, ecu_calls)`` (module docstring), and the actuators' delay line.
    ``ecu_calls``: every brake-ECU call of the sample, its arguments then its results (what the
    ECU's C package is verified on). The plant steps are the settings' (``fine``: a quarter
    of them, ``brake_loop_interval_fine``)."""
    sample_time, cycle = settings.sample_time, brakes.abs.cycle_s
    plant_step = settings.plant_step_s / (4 if fine else 1)
    name = "brake_loop_interval_fine" if fine else "brake_loop_interval"
    cycles = substeps_of(sample_time, cycle, "the controller period", "brake-ECU cycles")
    substeps = substeps_of(cycle, plant_step, "the brake-ECU cycle", "plant steps")
    line = DelayLine.of(brakes, cycle)
    layout = brake_state_layout(line)
    dynamics, outputs = per_kind_functions(car)
    step = rk4_step(dynamics, plant_step, substeps=1)
    ecu = brake_ecu_function(car, brakes, settings.regen_under_abs, settings.anti_lock)
    motor_power = car.powertrain.motor_power
    tau, rate = time_constants(brakes), rate_limits(brakes)
    s = ca.MX.sym("s", Sim.size())
    b = ca.MX.sym("b", layout.size())
    M_cmd = ca.MX.sym("M_cmd", Input.size())
    delta_rate, road, pin = ca.MX.sym("delta_rate"), ca.MX.sym("road", ROAD_SIZE), ca.MX.sym("pin")
    noise, imu = ca.MX.sym("noise", 4 * cycles), ca.MX.sym("imu", 3)
    n_ecu = EcuState.size()
    x_ecu, pending, lost = b[:n_ecu], b[n_ecu : n_ecu + line.size], b[layout.size() - 1]
    res = wheel_sensor.resolution
    sk = s
    calls = []  # each cycle's brake-ECU call: its arguments, then its results
    for c in range(cycles):
        measured = sk[WHEEL_SPEEDS] + noise[4 * c : 4 * c + 4]
        if res > 0:
            measured = ca.floor(measured / res + 0.5) * res
        arguments = [x_ecu, measured, imu, M_cmd, sk[APPLIED]]
        x_ecu, M_set = ecu(*arguments)
        calls += [*arguments, x_ecu, M_set]
        M_now, pending = line.advance(pending, M_set)
        lost += cycle * _regen_lost_W(M_set, M_cmd, sk, motor_power)
        for _ in range(substeps):
            sk = step(sk, M_now, delta_rate, road, tau, rate)
    sk, out = pinned(sk, outputs(sk, road), pin)
    f = ca.Function(
        name,
        [s, b, M_cmd, delta_rate, road, pin, noise, imu],
        [sk, ca.vertcat(x_ecu, pending, lost), out, ca.vertcat(*calls)],
        ["s", "b", "M_cmd", "delta_rate", "road", "pin", "noise", "imu"],
        ["s_next", "b_next", "outputs", "ecu_calls"],
    )
    return f, line


def brake_loop(
    car: CarModel, brakes: BrakeSystem, wheel_sensor: SensorSpec, settings: SimulationSettings
) -> BrakeLoop:
    """The compiled sample periods with the brake system's layer
    (:func:`brake_interval_function`), at the plant step and a quarter of it."""
    f, line = brake_interval_function(car, brakes, wheel_sensor, settings)
    fine, _ = brake_interval_function(car, brakes, wheel_sensor, settings, fine=True)
    cycles = round(settings.sample_time / brakes.abs.cycle_s)
    return BrakeLoop(Native(f), Native(fine), brake_state_layout(line), cycles, wheel_sensor.noise)
