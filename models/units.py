"""The SI unit of every named signal of the model and the closed loop, and what each unit is in
the seven base units (what an FMU's unit definitions carry).

Signs are those of :mod:`models.layout`. Dimensionless signals (slips, tyre utilisation, the
state of charge, friction coefficients) are "-".
"""

from __future__ import annotations

from models.layout import WHEEL_LABELS, Input

# FMI 2.0's base units, in its order: the SI seven and the radian
BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
# each unit as exponents of the base units
BASE_UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s^2": {"m": 1, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "1/s": {"s": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N m": {"kg": 1, "m": 2, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "A": {"A": 1},
}


def _per_wheel(prefix: str, unit: str) -> dict[str, str]:
    return {f"{prefix}_{w}": unit for w in WHEEL_LABELS}


SIGNAL_UNITS: dict[str, str] = {
    # the plant's state (models.layout.State)
    "u_f": "m/s",
    "v": "m/s",
    "r": "rad/s",
    "phi": "rad",
    "dphi": "rad/s",
    **_per_wheel("omega", "rad/s"),
    "x": "m",
    "y": "m",
    "psi": "rad",
    # the torques (models.layout.Input) and the closed loop's further signals
    **dict.fromkeys(Input.names(), "N m"),
    "delta": "rad",
    "soc": "-",
    "psi_ref": "rad",
    "x_ref": "m",
    "y_ref": "m",
    "E_braking": "J",
    "E_recuperated": "J",
    "E_stored": "J",
    "s_path": "m",
    # per-wheel tyre signals
    **_per_wheel("Fx", "N"),
    **_per_wheel("Fy", "N"),
    **_per_wheel("Fz", "N"),
    **_per_wheel("kappa", "-"),
    **_per_wheel("alpha", "rad"),
    **_per_wheel("util", "-"),
    **_per_wheel("mu", "-"),
    "mu_mean": "-",
    "mu": "-",
    # body accelerations, references, powertrain and sensors
    "a_x": "m/s^2",
    "a_y": "m/s^2",
    "f_x": "m/s^2",
    "f_y": "m/s^2",
    "r_des": "rad/s",
    "beta_ref": "rad",
    "P_motor": "W",
    "P_batt": "W",
    "P_stored": "W",
    "P_charge_max": "W",
    "motor_limit": "N m",
    "omega_m": "rad/s",
    "M_m": "N m",
    "V_batt": "V",
    "I_batt": "A",
}
