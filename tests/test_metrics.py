"""Metrics on synthetic traces with known answers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from workbench.sim.metrics import path_deviation, run_metrics, with_deviation


def synthetic(n=2001, dt=0.01, **columns):
    t = np.arange(n) * dt
    base = {
        "t": t, "x": t * 20.0, "y": np.zeros(n), "x_ref": t * 20.0, "y_ref": np.zeros(n),
        "u_f": np.full(n, 20.0), "v": np.zeros(n), "r": np.zeros(n), "r_des": np.zeros(n),
        "E_braking": np.zeros(n), "E_recuperated": np.zeros(n), "E_stored": np.zeros(n),
        "solve_time_us": np.full(n, 10.0),
        **{f"util_{w}": np.full(n, 0.5) for w in ("1r", "1l", "2r", "2l")},
    }  # fmt: skip
    base.update({k: (v(t) if callable(v) else v) for k, v in columns.items()})
    return pd.DataFrame(base)


def test_straight_path_offset_gives_that_deviation():
    tr = with_deviation(synthetic(y=lambda t: np.full_like(t, 2.0)), 0.01)
    np.testing.assert_allclose(tr["deviation"], 2.0, rtol=1e-12)
    m = run_metrics(tr, braking_start=14.0, sample_time=0.01)
    assert m["deviation_20s_m"] == pytest.approx(2.0) and m["max_deviation_m"] == pytest.approx(2.0)


def test_circle_inside_a_circle():
    """Car on a circle of radius 98 m, nominal path on 100 m: 2 m everywhere, at any phase lag."""
    theta = np.linspace(0, 1.5 * np.pi, 3001)
    lag = 0.05  # the car is behind the reference point: the distance is to the path, not the point
    d = path_deviation(98 * np.cos(theta - lag), 98 * np.sin(theta - lag),
                       100 * np.cos(theta), 100 * np.sin(theta), window=300)  # fmt: skip
    on_path = theta > lag  # before that the car is behind the path's start
    np.testing.assert_allclose(d[on_path], 2.0, atol=1e-3)  # chords: 100 (1 - cos(dtheta / 2))
    assert d[~on_path].max() > 2.0


def test_known_energy_flow_and_efficiency():
    P_brake, P_recup = 30e3, 18e3
    t_b = 14.0
    tr = with_deviation(
        synthetic(
            E_braking=lambda t: P_brake * np.clip(t - t_b, 0, None) + 5e3,  # 5 kJ before braking
            E_recuperated=lambda t: P_recup * np.clip(t - t_b, 0, None),
            E_stored=lambda t: 0.98 * P_recup * np.clip(t - t_b, 0, None),
        ),
        0.01,
    )
    m = run_metrics(tr, braking_start=t_b, sample_time=0.01)
    assert m["braking_energy_J"] == pytest.approx(P_brake * 6.0, rel=1e-9)
    assert m["recuperated_energy_J"] == pytest.approx(P_recup * 6.0, rel=1e-9)
    assert m["regen_efficiency"] == pytest.approx(0.6, rel=1e-9)
    assert m["stored_energy_J"] == pytest.approx(0.98 * P_recup * 6.0, rel=1e-9)


def test_saturation_time_sideslip_yaw_error_and_solve_times():
    n, dt = 2001, 0.01
    util = np.full(n, 0.5)
    util[1500:1600] = 0.97  # 1 s above 0.95 on the front left
    tr = with_deviation(
        synthetic(
            util_1l=util,
            v=lambda t: np.where(t > 10, 20.0 * np.tan(np.radians(3.0)), 0.0),
            r=lambda t: np.where(t >= 14, 0.1, 0.0),
            solve_time_us=np.arange(n, dtype=float),
        ),
        dt,
    )
    m = run_metrics(tr, braking_start=14.0, sample_time=dt)
    assert m["front_saturated_s"] == pytest.approx(1.0)
    assert m["max_tyre_utilisation"] == pytest.approx(0.97)
    assert m["max_sideslip_deg"] == pytest.approx(3.0)
    assert m["yaw_rate_rms_error"] == pytest.approx(0.1)  # over the braking phase
    assert m["solve_time_median_us"] == pytest.approx(1000.0)
    assert m["solve_time_max_us"] == pytest.approx(2000.0)


def test_deviation_at_20_s_is_empty_for_a_shorter_run():
    tr = with_deviation(synthetic(n=601), 0.01)
    assert np.isnan(run_metrics(tr, braking_start=3.0, sample_time=0.01)["deviation_20s_m"])


def test_braking_split_on_a_trace_with_known_torques(params):
    """The paper-evidence columns on a hand-made trace: coasting for 4 samples, then braking
    from (u_f, v) = (20, 1) m/s to (10, 0.5): the kinetic energy dropped is m (401 - 100.25) / 2;
    the motor brakes 600 of the 1600 N m a sample; the left friction brakes 200 N m more than the
    right; the front-right slip angle's median magnitude (its sign alternates) is 2 degrees;
    the envelope is the tyre's at that slip angle and the median friction."""
    from models.tyre import MagicFormulaTyre
    from workbench.sim.metrics import BRAKING_SPLIT_METRICS, braking_split_metrics

    n, coasting = 10, 4
    braking = np.arange(n) >= coasting
    alpha = np.radians([9.0, 9.0, 9.0, 9.0, 1.0, -2.0, 3.0, -2.0, 2.5, -1.5])
    trace = pd.DataFrame({
        "decel_cmd": np.where(braking, 2.0, 0.0),
        "u_f": np.r_[np.full(coasting, 25.0), np.linspace(20.0, 10.0, n - coasting)],
        "v": np.r_[np.zeros(coasting), np.linspace(1.0, 0.5, n - coasting)],
        "M_rb": np.where(braking, 600.0, 0.0),
        "M_fr1l": 400.0, "M_fr2l": 200.0, "M_fr1r": 300.0, "M_fr2r": 100.0,
        "alpha_1r": alpha, "mu_1r": np.r_[np.full(coasting, 0.9), [0.3] * 4, [0.35, 0.4]],
    })  # fmt: skip
    drop = 0.5 * params.vehicle.m * (20.0**2 + 1.0**2 - 10.0**2 - 0.5**2)
    split = braking_split_metrics(trace, 0.5 * drop, params)
    assert split["braking_share_of_ke"] == pytest.approx(0.5, rel=1e-12)
    assert split["motor_share"] == pytest.approx(600.0 / 1600.0, rel=1e-12)
    assert split["friction_left_minus_right_Nm"] == pytest.approx(200.0, rel=1e-12)
    assert split["front_slip_angle_deg"] == pytest.approx(2.0, rel=1e-12)
    envelope = MagicFormulaTyre(params.tyre).combined_envelope(np.radians(2.0), 0.3)
    assert split["front_envelope"] == pytest.approx(envelope, rel=1e-12)
    coast = braking_split_metrics(trace.assign(decel_cmd=0.0), 1e3, params)
    assert list(coast) == list(BRAKING_SPLIT_METRICS) and all(np.isnan(list(coast.values())))
