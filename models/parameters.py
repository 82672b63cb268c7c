"""Typed, validated, frozen parameter sets loaded from the YAML files in ``models/params``.

Every number the models use comes from here. A wrong or missing value raises
:class:`ParameterError`, whose message names the file, the key, the value and what is allowed.
An override file (``load_params(path)``) holds any subset of the sections ``vehicle``, ``tyre``,
``motor``, ``battery`` and replaces only the keys it names.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from models.advisor import battery_data, motor_data
from models.config_file import ConfigError, get_path, merged, read_mapping, validation_detail

PARAMS_PACKAGE = "models"


class ParameterError(ConfigError):
    """A parameter file is missing, unreadable, or holds a value outside its allowed range."""


class _Frozen(BaseModel):
    # every number finite: a NaN or an infinity in a parameter file is reported, never run
    model_config = ConfigDict(
        frozen=True, extra="forbid", arbitrary_types_allowed=True, allow_inf_nan=False
    )


def _range(lo: float, hi: float, *, strict_lo: bool = True) -> Any:
    return Field(gt=lo, lt=hi) if strict_lo else Field(ge=lo, lt=hi)


class VehicleParams(_Frozen):
    """Chassis of the 8-DOF model (paper Table 1), SI units; see ``params/vehicle.yaml``."""

    m: Annotated[float, _range(100.0, 1e4)]
    h_roll: Annotated[float, _range(0.0, 2.0, strict_lo=False)]
    a: Annotated[float, _range(0.1, 5.0)]
    b: Annotated[float, _range(0.1, 5.0)]
    theta_r: Annotated[float, _range(-0.5, 0.5)]
    I_z: Annotated[float, _range(10.0, 1e5)]
    I_y: Annotated[float, _range(10.0, 1e5)]
    I_x: Annotated[float, _range(10.0, 1e5)]
    I_xz: Annotated[float, _range(-1e4, 1e4)]
    k_phi1: Annotated[float, _range(0.0, 1e6, strict_lo=False)]
    k_phi2: Annotated[float, _range(0.0, 1e6, strict_lo=False)]
    c_phi1: Annotated[float, _range(0.0, 1e7, strict_lo=False)]
    c_phi2: Annotated[float, _range(0.0, 1e7, strict_lo=False)]
    l: Annotated[float, _range(0.2, 2.0)]
    h_rc: Annotated[float, _range(0.0, 2.0, strict_lo=False)]
    I_w: Annotated[float, _range(0.01, 100.0)]
    R: Annotated[float, _range(0.1, 1.0)]
    g: Annotated[float, _range(9.0, 10.0)]
    steering_ratio: Annotated[float, _range(5.0, 40.0)]
    max_friction_torque: Annotated[float, _range(100.0, 2e4)]
    longitudinal_load_transfer: bool
    v_eps: Annotated[float, _range(1e-4, 5.0)]
    omega_eps: Annotated[float, _range(1e-4, 10.0)]
    Fz_eps: Annotated[float, _range(1e-3, 500.0)]

    @model_validator(mode="after")
    def _roll_stable(self) -> VehicleParams:
        if self.c_phi1 + self.c_phi2 <= self.m * self.g * self.h_roll:
            raise ValueError(
                f"c_phi1 + c_phi2 = {self.c_phi1 + self.c_phi2} must exceed m g h_roll = "
                f"{self.m * self.g * self.h_roll:.1f} N m/rad, or the body rolls over statically"
            )
        return self

    @property
    def L(self) -> float:
        """Wheelbase a + b [m]."""
        return self.a + self.b

    @property
    def h_cg(self) -> float:
        """CG height above ground, h + h' [m]."""
        return self.h_rc + self.h_roll


class MagicFormulaCurve(_Frozen):
    """Shape C, curvature E and slip stiffness per unit load of one pure-slip curve."""

    C: Annotated[float, _range(1.0, 2.0)]
    E: Annotated[float, _range(-10.0, 1.0)]
    K_per_Fz: Annotated[float, _range(0.1, 200.0)]


class ReferenceCurve(_Frozen):
    """B, C, E of the book tyre whose peak slip normalises the combined-slip arguments."""

    B: Annotated[float, _range(0.1, 100.0)]
    C: Annotated[float, _range(1.0, 2.0)]
    E: Annotated[float, _range(-10.0, 1.0)]


class CombinedSlip(_Frozen):
    """Cosine weighting-function coefficients (Pacejka 2006, 4.3.2, no shifts)."""

    rBx1: Annotated[float, _range(0.0, 100.0)]
    rBx2: Annotated[float, _range(-100.0, 100.0)]
    rCx1: Annotated[float, _range(0.5, 2.0)]
    rBy1: Annotated[float, _range(0.0, 100.0)]
    rBy2: Annotated[float, _range(-100.0, 100.0)]
    rCy1: Annotated[float, _range(0.5, 2.0)]


class SimilarityReference(_Frozen):
    """The book tyre's pure-slip curves that the combined-slip weighting normalises slips to."""

    lateral: ReferenceCurve
    longitudinal: ReferenceCurve


class TyreParams(_Frozen):
    """Combined-slip Magic Formula, see ``params/tyre.yaml``."""

    lateral: MagicFormulaCurve
    longitudinal: MagicFormulaCurve
    combined: CombinedSlip
    similarity_reference: SimilarityReference


def _ascending(name: str, values: np.ndarray) -> None:
    if values.ndim != 1 or values.size < 4 or np.any(np.diff(values) <= 0):
        raise ValueError(f"{name} must be a strictly ascending list of at least 4 numbers")


class MotorParams(_Frozen):
    """Motor/generator at the front axle: ADVISOR MC_PM49 maps plus gear and fade (SI, shaft side).

    ``speed`` [rad/s] and ``gen_torque`` [N m, magnitudes >= 0, ascending] span the generating
    half of the efficiency map ``efficiency[speed, gen_torque]`` (electrical out / mechanical in);
    ``max_gen_torque`` [N m >= 0] is the limit at each ``speed``.
    """

    gear_ratio: Annotated[float, _range(1.0, 30.0)]
    omega_fade: Annotated[float, _range(0.1, 500.0)]
    corner_sharpness: Annotated[float, _range(1.0, 100.0)]
    speed: np.ndarray
    gen_torque: np.ndarray
    efficiency: np.ndarray
    max_gen_torque: np.ndarray

    @model_validator(mode="after")
    def _tables(self) -> MotorParams:
        _ascending("speed", self.speed)
        _ascending("gen_torque", self.gen_torque)
        if self.efficiency.shape != (self.speed.size, self.gen_torque.size):
            raise ValueError("efficiency must have one row per speed and one column per torque")
        if np.any(self.efficiency <= 0) or np.any(self.efficiency >= 1):
            raise ValueError("efficiency values must lie in (0, 1)")
        if self.max_gen_torque.shape != self.speed.shape or np.any(self.max_gen_torque < 0):
            raise ValueError("max_gen_torque must have one value >= 0 per speed")
        return self


class BatteryParams(_Frozen):
    """Pack of ADVISOR ESS_LI7_temp modules at one temperature (Rint model), pack-level SI values.

    ``soc`` grid [-]; ``voc`` [V], ``r_chg`` and ``r_dis`` [ohm] at each SoC; ``capacity_Ah``;
    ``coulombic_eff`` applied to charging current; ``v_max`` pack voltage limit [V].
    """

    soc: np.ndarray
    voc: np.ndarray
    r_chg: np.ndarray
    r_dis: np.ndarray
    capacity_Ah: Annotated[float, _range(0.1, 1e4)]
    coulombic_eff: Annotated[float, _range(0.5, 1.0, strict_lo=False)]
    v_max: Annotated[float, _range(1.0, 2000.0)]
    soc_initial: Annotated[float, _range(0.0, 1.0)]
    P_eps: Annotated[float, _range(1e-3, 1e4)]
    modules_in_series: int
    capacity_scale: float

    @model_validator(mode="after")
    def _tables(self) -> BatteryParams:
        _ascending("soc", self.soc)
        for name in ("voc", "r_chg", "r_dis"):
            values = getattr(self, name)
            if values.shape != self.soc.shape or np.any(values <= 0):
                raise ValueError(f"{name} must have one value > 0 per soc grid point")
        return self

    @property
    def nominal_energy_kWh(self) -> float:
        """Capacity times the open-circuit voltage at SoC 0.6 [kWh]."""
        return self.capacity_Ah * float(np.interp(0.6, self.soc, self.voc)) / 1000.0


class ModelParams(_Frozen):
    """Everything the shared model is built from."""

    vehicle: VehicleParams
    tyre: TyreParams
    motor: MotorParams
    battery: BatteryParams


class SensorSpec(_Frozen):
    """One measured signal: sample rate, noise, bias, quantisation and latency (signal units)."""

    rate_hz: Annotated[float, Field(gt=0.0, le=10000.0)]
    noise: Annotated[float, Field(ge=0.0)]  # 1-sigma white noise
    bias: Annotated[float, Field(ge=0.0)]  # 1-sigma of the run's constant offset
    resolution: Annotated[float, Field(ge=0.0)]  # quantisation step, 0 = none
    latency_s: Annotated[float, Field(ge=0.0, le=1.0)]


class SensorSet(_Frozen):
    """The car's sensors, see ``params/sensors.yaml``: the IMU's specific force, yaw rate, the
    four wheel speeds (one spec), the steer angle, motor speed and torque, battery V and I."""

    a_x: SensorSpec
    a_y: SensorSpec
    r: SensorSpec
    omega: SensorSpec
    delta: SensorSpec
    omega_m: SensorSpec
    M_m: SensorSpec
    V_batt: SensorSpec
    I_batt: SensorSpec


class ActuatorParams(_Frozen):
    """One kind of actuator: a first-order lag after a dead time, its slope limited (torques at
    the wheel)."""

    tau_s: Annotated[float, Field(gt=0.0, le=1.0)]  # time constant [s]
    dead_time_s: Annotated[float, Field(ge=0.0, le=0.1)]  # from set point to response [s]
    rate_Nm_s: Annotated[float, Field(gt=0.0)]  # largest slope of the torque [N m/s]


class Actuators(_Frozen):
    """The actuators of the seed's Figure 2: EMBs front, EHBs rear, the motor at the front axle."""

    emb: ActuatorParams
    ehb: ActuatorParams
    motor: ActuatorParams


class AbsParams(_Frozen):
    """The brake ECU's anti-lock braking calibration (``params/brakes.yaml``, docs/brakes.md)."""

    cycle_s: Annotated[float, Field(ge=0.001, le=0.02)]
    decel_threshold: Annotated[float, Field(gt=0.0, le=200.0)]  # -a [m/s^2]
    decel_margin: Annotated[float, Field(gt=0.0, le=200.0)]  # [m/s^2]
    accel_threshold: Annotated[float, Field(gt=0.0, le=200.0)]  # +a [m/s^2]
    accel_threshold_high: Annotated[float, Field(gt=0.0, le=500.0)]  # +A [m/s^2]
    accel_filter_s: Annotated[float, Field(gt=0.0, le=0.1)]
    slip_factor: Annotated[float, Field(gt=0.1, le=5.0)]
    slip_min: Annotated[float, Field(ge=0.0, le=0.5)]
    slip_speed_min: Annotated[float, Field(ge=0.0, le=1.0)]  # [m/s]
    speed_filter_s: Annotated[float, Field(gt=0.0, le=0.1)]
    friction_filter_s: Annotated[float, Field(gt=0.0, le=5.0)]
    mu_initial: Annotated[float, Field(gt=0.0, le=1.5)]
    friction_decay_per_s: Annotated[float, Field(ge=0.0, le=100.0)]  # [1/s]
    level_friction_share: Annotated[float, Field(ge=0.0, le=1.0)]
    dump_fraction: Annotated[float, Field(ge=0.0, lt=1.0)]
    hold_cycles: Annotated[int, Field(ge=1, le=100)]
    recovered_slip_fraction: Annotated[float, Field(gt=0.0, le=1.0)]
    reapply_fraction: Annotated[float, Field(ge=0.0, le=1.0)]
    increase_fast_time_s: Annotated[float, Field(gt=0.0, le=5.0)]
    increase_slow_time_s: Annotated[float, Field(gt=0.0, le=10.0)]
    reference_slack: Annotated[float, Field(ge=0.0, le=5.0)]  # [m/s^2]
    cutoff_speed: Annotated[float, Field(ge=0.0, le=10.0)]  # [m/s]

    @model_validator(mode="after")
    def _thresholds(self) -> AbsParams:
        if self.accel_threshold_high <= self.accel_threshold:
            raise ValueError("accel_threshold_high (+A) must be above accel_threshold (+a)")
        return self


class RegenUnderAbs(_Frozen):
    """How the brake ECU takes the motor's braking torque out when ABS acts on a front wheel."""

    blend_out_rate_Nm_s: Annotated[float, Field(gt=0.0)]
    blend_in_rate_Nm_s: Annotated[float, Field(gt=0.0)]


class BrakeSystem(_Frozen):
    """The brake system below the blending controller, see ``params/brakes.yaml``."""

    actuators: Actuators
    abs: AbsParams
    regen: RegenUnderAbs


def _read_yaml(path: Path | resources.abc.Traversable, label: str) -> dict[str, Any]:
    return read_mapping(path, ParameterError, "parameter", label)


def _validate(
    model: type[_Frozen], section: str, data: dict[str, Any], sources: list[tuple[str, dict]]
) -> Any:
    """Validate section ``data``; on failure name the file that supplied the offending key."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        loc = tuple(exc.errors()[0]["loc"])
        label = sources[-1][0]
        for source_label, source_data in reversed(sources):
            if get_path(source_data, loc)[0]:
                label = source_label
                break
        unknown = f"is not a known parameter; allowed keys: {sorted(model.model_fields)}"
        raise ParameterError(f"{label}: {validation_detail(exc, data, section, unknown)}") from None


DEFAULT_LABELS = {
    "vehicle": "models/params/vehicle.yaml",
    "tyre": "models/params/tyre.yaml",
    "motor": "models/params/powertrain.yaml",
    "battery": "models/params/powertrain.yaml",
}


@functools.cache
def _package_yaml(name: str, label: str) -> dict[str, Any]:
    """A file of the package's parameter folder, read once (callers get a copy)."""
    return _read_yaml(resources.files(PARAMS_PACKAGE) / "params" / name, label)


def _packaged(name: str, label: str) -> dict[str, Any]:
    return copy.deepcopy(_package_yaml(name, label))


def _default_data() -> dict[str, Any]:
    defaults = {
        "vehicle": _packaged("vehicle.yaml", DEFAULT_LABELS["vehicle"]),
        "tyre": _packaged("tyre.yaml", DEFAULT_LABELS["tyre"]),
    }
    defaults.update(_packaged("powertrain.yaml", DEFAULT_LABELS["motor"]))
    return defaults


def params_data(override: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The parameter files' keys as written (sections ``vehicle``, ``tyre``, ``motor``,
    ``battery``), the default set with ``override`` merged in, before validation."""
    return merged(_default_data(), override or {})


def load_params(override: Path | str | Mapping[str, Any] | None = None) -> ModelParams:
    """Load the default parameter set, optionally overridden key by key from one YAML file (or
    from such a file's content, a mapping).

    The override may hold the sections ``vehicle``, ``tyre``, ``motor`` and ``battery``
    (the last two as in ``params/powertrain.yaml``). Raises :class:`ParameterError`.
    """
    defaults = _default_data()
    default_labels = DEFAULT_LABELS
    over: dict[str, Any] = {}
    over_label = ""
    if isinstance(override, Mapping):
        over_label, over = "the given parameters", dict(override)
    elif override is not None:
        over_label = str(override)
        over = _read_yaml(Path(override), over_label)
    if over:
        unknown = sorted(set(over) - set(default_labels))
        if unknown:
            raise ParameterError(
                f"{over_label}: section '{unknown[0]}' is not known; allowed sections: "
                f"{sorted(default_labels)}."
            )

    def sources(section: str) -> list[tuple[str, dict]]:
        srcs = [(default_labels[section], defaults[section])]
        if section in over:
            if not isinstance(over[section], Mapping):
                raise ParameterError(f"{over_label}: section '{section}' must be a mapping.")
            srcs.append((over_label, over[section]))
        return srcs

    def section(name: str) -> dict[str, Any]:
        return merged(defaults[name], over.get(name, {}))

    vehicle = _validate(VehicleParams, "vehicle", section("vehicle"), sources("vehicle"))
    tyre = _validate(TyreParams, "tyre", section("tyre"), sources("tyre"))

    motor_cfg = section("motor")
    motor_label = sources("motor")[-1][0]
    motor_raw = _packaged(str(motor_cfg.pop("data_file", "")), f"motor data ({motor_label})")
    motor = _validate(
        MotorParams, "motor", {**motor_cfg, **motor_data(motor_raw)}, sources("motor")
    )

    battery_cfg = section("battery")
    battery_label = sources("battery")[-1][0]
    battery_raw = _packaged(
        str(battery_cfg.pop("data_file", "")), f"battery data ({battery_label})"
    )
    battery = _validate(
        BatteryParams,
        "battery",
        battery_data(battery_raw, battery_cfg, battery_label, ParameterError),
        sources("battery"),
    )
    return ModelParams(vehicle=vehicle, tyre=tyre, motor=motor, battery=battery)


def _load_section(model: type[_Frozen], name: str, override: Path | str | None) -> Any:
    """``params/<name>.yaml`` validated as ``model``, overridden key by key from one file."""
    label = f"models/params/{name}.yaml"
    defaults = _packaged(f"{name}.yaml", label)
    sources: list[tuple[str, dict]] = [(label, defaults)]
    data = defaults
    if override is not None:
        over = _read_yaml(Path(override), str(override))
        sources.append((str(override), over))
        data = merged(defaults, over)
    return _validate(model, name, data, sources)


def load_sensors(override: Path | str | None = None) -> SensorSet:
    """The sensor set of ``params/sensors.yaml``, optionally overridden key by key (any signal's
    ``rate_hz``, ``noise``, ``bias``, ``resolution``, ``latency_s``) from one YAML file.
    Raises :class:`ParameterError`."""
    return _load_section(SensorSet, "sensors", override)


def load_brakes(override: Path | str | None = None) -> BrakeSystem:
    """The brake system of ``params/brakes.yaml`` (actuators, ABS, regeneration under ABS),
    optionally overridden key by key from one YAML file. Raises :class:`ParameterError`."""
    return _load_section(BrakeSystem, "brakes", override)
