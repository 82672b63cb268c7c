"""A plant FMU as a study's plant: an FMI 2.0 co-simulation FMU from the user's own tool (or the
workbench's own, ``workbench codegen plant --fmu``) in place of the built-in 8-DOF model.

A study's ``plant: {fmu: car.fmu, map: {inputs: ..., outputs: ..., start: ...}}`` says which of
the FMU's variables are which of the workbench's signals:

- ``inputs``: workbench signal -> FMU input. Required: the five torques (``M_fr1r`` ...
  ``M_rb``, N m, >= 0, already within the motor's limit) and the steering, ``delta_rate``
  (rad/s) or ``delta`` (rad, the workbench integrating the driver's rate). Optional: ``tau``
  (the actuator lag, s), ``pin`` (1 while the nominal path is kept on the car), ``road[i]``
  (the workbench's road vector, 1-based: :func:`workbench.sim.scenarios.road_vector`).
- ``outputs``: workbench signal -> FMU output, any name of the simulation state
  (:data:`workbench.sim.closed_loop.Sim`) or its signals (:data:`OUTPUTS`). Required:
  :data:`REQUIRED_OUTPUTS`, what the sensors, the estimator, the supervisor and the controllers
  read (the plant state, the steer angle, the state of charge, the IMU's specific force, the
  motor's speed and torque, the battery's voltage and current, the motor's torque limit).
- ``start``: workbench signal of the state -> FMU parameter, set to the driver's start (speed,
  steady turn) before the FMU initialises; where a signal has none, the FMU's own start holds.

What the map leaves out: the nominal path (``psi_ref``, ``x_ref``, ``y_ref``) and the distance
``s_path`` are integrated by the workbench at the sample (explicit Euler), the path kept on the
car until the driver brakes as with the built-in plant; ``r_des`` and ``beta_ref`` come from the
workbench's reference model (:func:`models.steady_state.reference_model`); the friction under
the wheels is the scenario's ``mu``; every other signal is NaN, and the metrics that need it
(tyre utilisation, the energies, the braking split) are NaN: not available, never guessed.

The FMU is stepped once per controller sample (its communication step), its inputs held over it.
A bad map is refused before any run, in one paragraph naming the key, the value and what is
allowed (:class:`PlantFmuError`).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field

from models.build import CarModel
from models.layout import WHEEL_LABELS, Input, State
from models.steady_state import reference_model
from models.units import BASE_ORDER, BASE_UNITS, SIGNAL_UNITS
from workbench.files import file_sha256
from workbench.sim.closed_loop import OUTPUTS, ROAD_SIZE, Sim
from workbench.sim.scenarios import Strict

REQUIRED_INPUTS = Input.names()
STEERING = ("delta_rate", "delta")
OPTIONAL_INPUTS = ("tau", "pin", *(f"road[{i + 1}]" for i in range(ROAD_SIZE)))
REQUIRED_OUTPUTS = (*State.names(), "delta", "soc", "f_x", "f_y", "omega_m", "M_m", "V_batt",
                    "I_batt", "motor_limit")  # fmt: skip
# the inputs' units beside the signals' (SIGNAL_UNITS has the torques and delta)
INPUT_UNITS = SIGNAL_UNITS | {"delta_rate": "rad/s", "tau": "s"}
# integrated or computed by the workbench where the map leaves them out
PATH = ("psi_ref", "x_ref", "y_ref")
_OUT = {name: i for i, name in enumerate(OUTPUTS)}


class PlantFmuError(ValueError):
    """A plant FMU or its map that cannot be used: one paragraph saying which key and why."""


class PlantMap(Strict):
    """Which FMU variable is which workbench signal (module docstring)."""

    inputs: dict[str, str]
    outputs: dict[str, str]
    start: dict[str, str] = Field(default_factory=dict)


class PlantFmuConfig(Strict):
    """A study's ``plant`` key: the FMU file (relative to the study file) and its map, or
    ``map: workbench`` for the workbench's own plant FMU (:func:`own_plant_map`)."""

    fmu: str = Field(min_length=1)
    map: PlantMap | Literal["workbench"]


@dataclass(frozen=True)
class PlantFmu:
    """A checked plant FMU: its file, its content's digest (part of every run's identity) and
    its map."""

    path: Path
    sha256: str
    map: PlantMap


def own_plant_map() -> PlantMap:
    """The map of the workbench's own plant FMU (``workbench codegen plant --fmu``): every
    signal, the road, the lag and the path's pin."""
    road = {f"road[{i + 1}]": f"road[{i + 1}]" for i in range(ROAD_SIZE)}
    return PlantMap(
        inputs={name: f"M_cmd.{name}" for name in Input.names()}
        | {"delta_rate": "delta_rate", "tau": "tau", "pin": "pin"} | road,
        outputs={name: f"s_next.{name}" for name in Sim.names()}
        | {name: f"outputs.{name}" for name in OUTPUTS},
        start={name: f"start.s.{name}" for name in Sim.names()},
    )  # fmt: skip


def _exponents(unit) -> tuple[tuple[int, ...], float, float] | None:
    base = unit.baseUnit
    if base is None:
        return None
    return (tuple(int(getattr(base, k) or 0) for k in BASE_ORDER), float(base.factor or 1.0),
            float(base.offset or 0.0))  # fmt: skip


def check_plant_fmu(config: PlantFmuConfig, base: Path, sample_time: float) -> PlantFmu:
    """The FMU and its map checked against its model description (module docstring);
    PlantFmuError otherwise. ``base``: the study file's folder."""
    path = (base / config.fmu) if not Path(config.fmu).is_absolute() else Path(config.fmu)
    md = _model_description(config, path, sample_time)
    m = own_plant_map() if config.map == "workbench" else config.map
    _check_map(m, {v.name: v for v in md.modelVariables},
               {u.name: _exponents(u) for u in md.unitDefinitions})  # fmt: skip
    return PlantFmu(path, file_sha256(path), m)


def _model_description(config: PlantFmuConfig, path: Path, sample_time: float):
    """The model description of the FMU at ``path``: an FMI 2.0 co-simulation FMU that can
    step at the study's ``sample_time`` [s]; PlantFmuError otherwise."""
    from fmpy import read_model_description

    where = "'plant.fmu'"
    if not path.is_file():
        raise PlantFmuError(f"{where} = {config.fmu!r}: no such file ({path}).")
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # fmpy raises plain Exceptions for a file that is not an FMU
        raise PlantFmuError(f"{where} = {config.fmu!r} is not a readable FMU: {exc}.") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise PlantFmuError(
            f"{where} = {config.fmu!r}: an FMI 2.0 co-simulation FMU is needed; this one is FMI "
            f"{md.fmiVersion}{'' if md.coSimulation else ' without co-simulation'}."
        )
    step = md.defaultExperiment.stepSize if md.defaultExperiment else None
    if step and not md.coSimulation.canHandleVariableCommunicationStepSize:
        ratio = sample_time / float(step)
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise PlantFmuError(
                f"{where}: the FMU steps only in multiples of {float(step):g} s, and the study's "
                f"sample time {sample_time:g} s is not one; set simulation.controller_rate_hz so "
                "that it is."
            )
    return md


def _check_variable(variables: dict, units: dict, section: str, signal: str, name: str,
                    causalities: tuple[str, ...]) -> None:  # fmt: skip
    """The FMU's variable ``name`` that the map's ``section.signal`` names: a Real of one of
    ``causalities``, in the signal's SI unit where the FMU states one; PlantFmuError
    otherwise."""
    key = f"'plant.map.{section}.{signal}' = {name!r}"
    v = variables.get(name)
    if v is None:
        raise PlantFmuError(f"{key}: the FMU has no variable {name!r}.")
    if v.causality not in causalities or v.type != "Real":
        raise PlantFmuError(
            f"{key}: that variable is a {v.type} {v.causality}; a Real "
            f"{' or '.join(causalities)} is needed here."
        )
    expected = INPUT_UNITS.get(signal) if section == "inputs" else SIGNAL_UNITS.get(signal)
    if v.unit and expected and expected in BASE_UNITS:
        want = tuple(BASE_UNITS[expected].get(k, 0) for k in BASE_ORDER)
        have = units.get(v.unit)
        if have is not None and (have[0] != want or have[1] != 1.0 or have[2] != 0.0):
            raise PlantFmuError(
                f"{key}: its unit is {v.unit!r}, but {signal} is in {expected} (the "
                "workbench converts nothing: map a variable in SI units)."
            )


def _check_map(m: PlantMap, variables: dict, units: dict) -> None:
    """Every signal the map names is one the workbench knows, mapped to a fitting variable
    (:func:`_check_variable`), and the map drives and reads what the workbench must;
    PlantFmuError otherwise."""
    known_inputs = (*REQUIRED_INPUTS, *STEERING, *OPTIONAL_INPUTS)
    for signal, name in m.inputs.items():
        if signal not in known_inputs:
            raise PlantFmuError(
                f"'plant.map.inputs.{signal}': not a signal the workbench drives; it drives "
                f"{', '.join(REQUIRED_INPUTS)}, delta_rate or delta, tau, pin, "
                f"road[1..{ROAD_SIZE}]."
            )
        _check_variable(variables, units, "inputs", signal, name, ("input",))
    for signal, name in m.outputs.items():
        if signal not in Sim.names() and signal not in OUTPUTS:
            raise PlantFmuError(
                f"'plant.map.outputs.{signal}': not a workbench signal; the signals are the "
                "simulation state's and the closed loop's (docs/fmi.md)."
            )
        _check_variable(variables, units, "outputs", signal, name, ("output",))
    for signal, name in m.start.items():
        if signal not in Sim.names():
            raise PlantFmuError(
                f"'plant.map.start.{signal}': not a signal of the simulation state "
                f"({', '.join(Sim.names())})."
            )
        _check_variable(variables, units, "start", signal, name, ("parameter", "input"))
    missing = [s for s in REQUIRED_INPUTS if s not in m.inputs]
    if not any(s in m.inputs for s in STEERING):
        missing.append("delta_rate (or delta)")
    if missing:
        raise PlantFmuError(
            f"'plant.map.inputs' lacks {', '.join(missing)}: the workbench must be able to "
            "brake each wheel and steer the FMU."
        )
    missing = [s for s in REQUIRED_OUTPUTS if s not in m.outputs]
    if missing:
        raise PlantFmuError(
            f"'plant.map.outputs' lacks {', '.join(missing)}: the sensors, the estimator, the "
            "supervisor and the controllers read them."
        )


class FmuPlantLoop:
    """The closed loop's plant as an FMU, stepped through fmpy: :meth:`start` and
    :meth:`interval` give the simulation state and signals as the built-in plant does (NaN
    where the map leaves a signal out and the workbench cannot compute it)."""

    def __init__(self, plant: PlantFmu, car: CarModel, sample_time: float) -> None:
        from fmpy import extract, read_model_description

        self.plant, self.car, self.dt = plant, car, sample_time
        self.md = read_model_description(str(plant.path))
        self.folder = extract(str(plant.path), tempfile.mkdtemp(prefix="plant_fmu_"))
        refs = {v.name: v.valueReference for v in self.md.modelVariables}
        m = plant.map
        self.in_signals = list(m.inputs)
        self.in_refs = [refs[m.inputs[s]] for s in self.in_signals]
        self.out_refs = [refs[name] for name in m.outputs.values()]
        names = list(Sim.names())
        self.state_at = [(names.index(s), j) for j, s in enumerate(m.outputs) if s in names]
        self.out_at = [(_OUT[s], j) for j, s in enumerate(m.outputs) if s in _OUT]
        self.start_map = [(names.index(s), refs[n]) for s, n in m.start.items()]
        self.own_path = [name for name in PATH if name not in m.outputs]
        self.own = {name: name not in m.outputs for name in ("s_path", "r_des", "beta_ref")}
        self.mu_mapped = "mu_mean" in m.outputs
        self.delta_mapped = "delta" in m.outputs
        self.delta = 0.0  # the steer angle the workbench integrates, for an FMU that takes it
        # the state entries the run's failure test may read: mapped, or computed here
        self.known = np.zeros(Sim.size(), dtype=bool)
        for i, _ in self.state_at:
            self.known[i] = True
        for name in (*self.own_path, "s_path", "delta"):
            self.known[Sim[name]] = True
        self.slave: Any = None  # fmpy's FMU2Slave while a run is on

    def _inputs(self, applied: np.ndarray, delta_rate: float, delta: float, road: np.ndarray,
                tau: float, pin: float) -> list[float]:  # fmt: skip
        values = {name: float(applied[i]) for i, name in enumerate(Input.names())}
        values |= {"delta_rate": delta_rate, "delta": delta, "tau": tau, "pin": pin}
        values |= {f"road[{i + 1}]": float(road[i]) for i in range(ROAD_SIZE)}
        return [values[s] for s in self.in_signals]

    def _read(self, s_before: np.ndarray | None, road: np.ndarray, pin: float) -> tuple:
        got = np.array(self.slave.getReal(self.out_refs))
        s = np.full(Sim.size(), np.nan)
        out = np.full(len(OUTPUTS), np.nan)
        for i, j in self.state_at:
            s[i] = got[j]
        for i, j in self.out_at:
            out[i] = got[j]
        if not self.delta_mapped:  # the FMU takes the angle: the workbench's is the truth
            s[Sim.delta] = self.delta
        if not self.mu_mapped:  # the road the study states: the FMU's own cannot be seen
            out[_OUT["mu_mean"]] = road[0]
            for w in WHEEL_LABELS:
                out[_OUT[f"mu_{w}"]] = road[0]
        if self.own["r_des"] or self.own["beta_ref"]:
            r_des, beta_ref = reference_model(
                self.car.vehicle,
                float(s[Sim.u_f]),
                float(s[Sim.delta]),
                float(out[_OUT["mu_mean"]]),
            )
            if self.own["r_des"]:
                out[_OUT["r_des"]] = float(r_des)
            if self.own["beta_ref"]:
                out[_OUT["beta_ref"]] = float(beta_ref)
        speed = math.hypot(s[Sim.u_f], s[Sim.v])
        if self.own["s_path"]:
            s[Sim.s_path] = 0.0 if s_before is None else s_before[Sim.s_path] + self.dt * speed
        if self.own_path:
            if s_before is None or pin > 0.5:  # on the car, course matched
                on_car = {"x_ref": s[Sim.x], "y_ref": s[Sim.y],
                          "psi_ref": s[Sim.psi] + math.atan2(s[Sim.v], s[Sim.u_f])
                          - out[_OUT["beta_ref"]]}  # fmt: skip
                for name in self.own_path:
                    s[Sim[name]] = on_car[name]
            else:  # the reference continues on its own course, explicit Euler
                course = s_before[Sim.psi_ref] + out[_OUT["beta_ref"]]
                step = self.dt * speed
                moved = {"psi_ref": s_before[Sim.psi_ref] + self.dt * out[_OUT["r_des"]],
                         "x_ref": s_before[Sim.x_ref] + step * math.cos(course),
                         "y_ref": s_before[Sim.y_ref] + step * math.sin(course)}  # fmt: skip
                for name in self.own_path:
                    s[Sim[name]] = moved[name]
        return s, out

    def start(self, s0: np.ndarray, road: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """A new instance, its start parameters from ``s0``, initialised: (s, outputs) at t = 0."""
        from fmpy.fmi2 import FMU2Slave

        self.close()
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.folder,
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName="plant")  # fmt: skip
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        for i, ref in self.start_map:
            self.slave.setReal([ref], [float(s0[i])])
        self.slave.enterInitializationMode()
        zero = np.zeros(Input.size())
        self.delta = float(s0[Sim.delta])
        self.slave.setReal(self.in_refs, self._inputs(zero, 0.0, self.delta, road, tau, 1.0))
        self.slave.exitInitializationMode()
        self.t = 0.0
        return self._read(None, road, 1.0)

    def interval(self, s: np.ndarray, applied: np.ndarray, delta_rate: float, road: np.ndarray,
                 tau: float, pin: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """One sample: the inputs held over it, one do-step; (s_next, outputs at s_next)."""
        values = self._inputs(applied, delta_rate, self.delta, road, tau, pin)
        self.slave.setReal(self.in_refs, values)
        self.slave.doStep(currentCommunicationPoint=self.t, communicationStepSize=self.dt)
        self.t += self.dt
        self.delta += self.dt * delta_rate
        return self._read(s, road, pin)

    def close(self) -> None:
        """Free the running instance, if any."""
        if self.slave is not None:
            self.slave.terminate()
            self.slave.freeInstance()
            self.slave = None
