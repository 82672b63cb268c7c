"""ADVISOR's data files (NREL's ADVanced VehIcle SimulatOR: the MC_PM49 motor map and the
ESS_LI7 battery tables in ``models/params/``) as the parameter sets' tables: the motor map's
generating half, the battery pack's values at its temperature."""

from __future__ import annotations

from typing import Any

import numpy as np

from models.config_file import ConfigError


def motor_data(raw: dict[str, Any]) -> dict[str, Any]:
    """Generating half of the ADVISOR map, torques as magnitudes in ascending order."""
    torque = np.asarray(raw["map_trq"], dtype=float)
    eff = np.asarray(raw["eff_map"], dtype=float)
    gen = torque <= 0
    order = np.argsort(-torque[gen])
    return {
        "speed": np.asarray(raw["map_spd_rad_s"], dtype=float),
        "gen_torque": np.abs(torque[gen][order]),
        "efficiency": eff[:, gen][:, order],
        "max_gen_torque": -np.asarray(raw["max_gen_trq"], dtype=float),
    }


def battery_data(
    raw: dict[str, Any], cfg: dict[str, Any], label: str, error: type[ConfigError]
) -> dict[str, Any]:
    """Pack values from the per-module ADVISOR tables at ``cfg['temperature_C']``; ``error``
    names the file (``label``) and the key where ``cfg`` holds what is not allowed."""
    allowed = {"temperature_C", "modules_in_series", "capacity_scale", "soc_initial", "P_eps"}
    unknown = sorted(set(cfg) - allowed)
    if unknown:
        raise error(
            f"{label}: key 'battery.{unknown[0]}' is not a known parameter; allowed keys: "
            f"{sorted(allowed | {'data_file'})}."
        )
    temps = np.asarray(raw["tmp_C"], dtype=float)
    t = cfg.get("temperature_C")
    if not isinstance(t, int | float) or not temps[0] <= t <= temps[-1]:
        raise error(
            f"{label}: 'battery.temperature_C' = {t!r} is not allowed: must be a number within the "
            f"data's temperatures {temps[0]}..{temps[-1]} C."
        )
    n = cfg.get("modules_in_series")
    scale = cfg.get("capacity_scale")
    if not isinstance(n, int) or n < 1:
        raise error(
            f"{label}: 'battery.modules_in_series' = {n!r} is not allowed: must be an integer >= 1."
        )
    if not isinstance(scale, int | float) or scale <= 0:
        raise error(
            f"{label}: 'battery.capacity_scale' = {scale!r} is not allowed: must be a number > 0."
        )
    module = raw["per_module"]

    def at_t(table: list[list[float]]) -> np.ndarray:
        arr = np.asarray(table, dtype=float)
        return np.array([np.interp(t, temps, arr[:, j]) for j in range(arr.shape[1])])

    return {
        "soc": np.asarray(raw["soc"], dtype=float),
        "voc": at_t(module["voc_V"]) * n,
        "r_chg": at_t(module["r_chg_ohm"]) * n / scale,
        "r_dis": at_t(module["r_dis_ohm"]) * n / scale,
        "capacity_Ah": float(np.interp(t, temps, raw["max_ah_cap_Ah"])) * scale,
        "coulombic_eff": float(np.interp(t, temps, raw["coulombic_eff"])),
        "v_max": float(module["max_volts_V"]) * n,
        "soc_initial": cfg.get("soc_initial"),
        "P_eps": cfg.get("P_eps"),
        "modules_in_series": n,
        "capacity_scale": float(scale),
    }
