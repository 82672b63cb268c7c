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
        "decel_cmd": np.where(braking, 0.5, 0.0),  # any demand > 0 is braking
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
    # a demand the car did not follow (no speed lost, no torque): no shares, not infinities
    still = trace.assign(u_f=20.0, v=1.0, M_rb=0.0, M_fr1l=0.0, M_fr2l=0.0, M_fr1r=0.0, M_fr2r=0.0)
    held = braking_split_metrics(still, 1e3, params)
    assert np.isnan(held["braking_share_of_ke"]) and np.isnan(held["motor_share"])


def test_deviation_from_each_reference():
    """The entry line: |y|. The circle the car runs at t = 0: the one its speed and yaw rate
    give (radius V / r, centre on the left normal of its course atan2(v, u_f) + psi), so a car
    that keeps its speed and yaw rate stays on it (exact kinematics, either turn direction) and
    a point 2 m from its start along that normal is 2 m off. The driver's path: the Circle's own
    distance; without one, a one-line error naming the option."""
    from workbench.sim.driver import Circle

    n, dt = 401, 0.01
    t = np.arange(n) * dt
    for r in (0.1, -0.25):
        u_f, v, psi0, x0, y0 = 20.0, 1.0, 0.3, 5.0, -3.0
        speed, course0 = np.hypot(u_f, v), np.arctan2(v, u_f) + psi0
        course = course0 + r * t
        x = x0 + speed / r * (np.sin(course) - np.sin(course0))
        y = y0 - speed / r * (np.cos(course) - np.cos(course0))
        x[-1] = x0 - 2.0 * np.sin(course0) * np.sign(r)  # 2 m toward the centre from the start
        y[-1] = y0 + 2.0 * np.cos(course0) * np.sign(r)
        later = np.where(np.arange(n) == 0, 1.0, 1.5)  # only the first sample's state counts
        trace = synthetic(n=n, x=x, y=y, u_f=u_f * later, v=v, r=r * later, psi=psi0 + r * t)
        deviation = with_deviation(trace, dt, "initial_circle")["deviation"].to_numpy()
        np.testing.assert_allclose(deviation[:-1], 0.0, atol=1e-9)
        assert deviation[-1] == pytest.approx(2.0, rel=1e-9)
    lateral = synthetic(n=n, y=lambda t: np.sin(t) - 0.5, y_ref=3.0)  # a nominal path elsewhere
    np.testing.assert_allclose(with_deviation(lateral, dt, "entry_line")["deviation"],
                               np.abs(np.sin(t) - 0.5), rtol=1e-12)  # fmt: skip
    # the nominal path, the default: a car half a second behind its reference point on the
    # same straight is on the path, within the window of samples it is compared with
    behind = synthetic(n=n, x=lambda t: 20.0 * (t - 0.5))
    on_path = with_deviation(behind, dt)["deviation"][t >= 0.5]  # before: behind its start
    assert on_path.max() == pytest.approx(0.0, abs=1e-9)
    path = Circle(kind="circle", radius_m=50.0, entry_m=30.0)
    points = synthetic(n=3, x=np.array([0.0, 30.0, 30.0]), y=np.array([3.0, 50.0, 99.0]))
    np.testing.assert_allclose(with_deviation(points, dt, "driver_path", path)["deviation"],
                               [3.0, 50.0, 1.0], rtol=1e-12)  # fmt: skip
    with pytest.raises(ValueError, match="'driver_path' needs the driver's path"):
        with_deviation(points, dt, "driver_path")


def test_yaw_error_is_against_the_reference_from_the_first_braking_sample():
    """r - r_des (not r + r_des) over the braking phase, its first sample included when the
    start lies a rounding error above it; p99 of the step times is numpy's; an exactly 0.95
    utilisation is not saturated."""
    n, dt = 2001, 0.01
    r = np.zeros(n)
    r[1400] = 0.5  # only the phase's first sample errs, by 0.5 - 0.2
    util = np.full(n, 0.95)
    util[:10] = 0.96
    tr = with_deviation(synthetic(r=r, r_des=np.full(n, 0.2), util_1r=util,
                                  solve_time_us=np.arange(n, dtype=float)), dt)  # fmt: skip
    start = float(tr["t"].iloc[1400]) + 1e-12
    m = run_metrics(tr, braking_start=start, sample_time=dt)
    expected = np.sqrt((0.3**2 + 600 * 0.2**2) / 601)  # 601 samples from t = 14 s to 20 s
    assert m["yaw_rate_rms_error"] == pytest.approx(expected, rel=1e-12)
    assert m["solve_time_p99_us"] == pytest.approx(np.percentile(np.arange(n), 99), rel=1e-12)
    assert m["front_saturated_s"] == pytest.approx(10 * dt, rel=1e-12)


def test_a_run_that_ends_before_braking_or_never_solves():
    """Ended before its braking start: no braking energy and no efficiency, a yaw error of 0
    over the empty phase; a family without an optimiser (no step times): NaN solve times."""
    tr = with_deviation(synthetic(n=601, solve_time_us=np.full(601, np.nan)), 0.01)
    m = run_metrics(tr, braking_start=14.0, sample_time=0.01)
    lost = run_metrics(tr.assign(deviation=np.nan), braking_start=14.0, sample_time=0.01)
    assert np.isnan(lost["max_deviation_m"])  # no finite deviation: none, not an error
    assert m["braking_energy_J"] == 0.0 and m["recuperated_energy_J"] == 0.0
    assert np.isnan(m["regen_efficiency"]) and m["yaw_rate_rms_error"] == 0.0
    for name in ("solve_time_median_us", "solve_time_p99_us", "solve_time_max_us"):
        assert np.isnan(m[name])


def test_estimation_metrics_on_a_known_estimate():
    """The estimate's side slip 1 degree off, its yaw rate 0.02 rad/s off, its friction's last
    estimate, the NEES's mean and the rejected updates' count; NaN without an estimate."""
    from workbench.sim.metrics import ESTIMATION_METRICS

    n = 500
    beta = np.radians(2.0)
    mu_est = np.full(n, np.nan)
    mu_est[::7] = np.linspace(0.5, 0.31, mu_est[::7].size)
    estimate = dict(u_f_est=20.0, v_est=20.0 * np.tan(beta + np.radians(1.0)),
                    r_est=lambda t: 0.1 + 0.02 * np.where(np.arange(t.size) % 2, 1.0, -1.0),
                    mu_est=mu_est, nees=lambda t: np.arange(t.size) % 5, vse_rejected=lambda t:
                    (np.arange(t.size) % 50 == 0).astype(float))  # fmt: skip
    tr = with_deviation(synthetic(n=n, v=20.0 * np.tan(beta), r=0.1, **estimate), 0.01)
    m = run_metrics(tr, braking_start=2.0, sample_time=0.01)
    assert m["sideslip_est_rms_deg"] == pytest.approx(1.0, rel=1e-9)
    assert m["yaw_rate_est_rms"] == pytest.approx(0.02, rel=1e-9)
    assert m["mu_est_end"] == pytest.approx(0.31, rel=1e-12)
    assert m["mean_nees"] == pytest.approx(2.0, rel=1e-12)
    assert m["vse_rejected"] == 10.0
    known_mu = run_metrics(tr.assign(mu_est=np.nan), braking_start=2.0, sample_time=0.01)
    assert np.isnan(known_mu["mu_est_end"])  # the state estimated, the friction known
    assert known_mu["yaw_rate_est_rms"] == pytest.approx(0.02, rel=1e-9)
    truth = run_metrics(with_deviation(synthetic(n=n), 0.01), braking_start=2.0, sample_time=0.01)
    assert all(np.isnan(truth[name]) for name in ESTIMATION_METRICS)


def _segment_distance(px, py, ax, ay, bx, by):
    """Distance of a point to the segment a-b: the nearer end, or the foot of the normal."""
    dx, dy = bx - ax, by - ay
    if dx == dy == 0.0:
        return float(np.hypot(px - ax, py - ay))
    s = min(max(((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy), 0.0), 1.0)
    return float(np.hypot(px - ax - s * dx, py - ay - s * dy))


@pytest.mark.parametrize("window", [1, 3])
def test_path_deviation_equals_a_loop_over_the_windowed_segments(window):
    """Each point against the reference's segments j within ``window`` samples of its own
    (max(0, i - w) <= j <= min(n - 2, i + w)), by a plain loop: a coarse random polyline with a
    repeated point (a car at rest), the car ahead of it by a segment or two; one point alone
    is its distance to the one reference point."""
    rng = np.random.default_rng(7)
    n = 40
    x_ref, y_ref = np.cumsum(rng.uniform(0.0, 10.0, n)), np.cumsum(rng.normal(0.0, 4.0, n))
    x_ref[12], y_ref[12] = x_ref[11], y_ref[11]
    x, y = x_ref + rng.uniform(-5.0, 25.0, n), y_ref + rng.normal(0.0, 3.0, n)
    loop = [min(_segment_distance(x[i], y[i], x_ref[j], y_ref[j], x_ref[j + 1], y_ref[j + 1])
                for j in range(max(0, i - window), min(n - 2, i + window) + 1))
            for i in range(n)]  # fmt: skip
    np.testing.assert_allclose(path_deviation(x, y, x_ref, y_ref, window), loop, rtol=1e-12)
    one = path_deviation(x[:1], y[:1], x_ref[:1], y_ref[:1], window)
    np.testing.assert_allclose(one, np.hypot(x[0] - x_ref[0], y[0] - y_ref[0]), rtol=1e-12)
    two = path_deviation(x[:2], y[:2], x_ref[:2], y_ref[:2], window)
    np.testing.assert_allclose(two, loop_two := [
        _segment_distance(x[i], y[i], x_ref[0], y_ref[0], x_ref[1], y_ref[1]) for i in (0, 1)
    ], rtol=1e-12)  # fmt: skip
    assert loop_two != list(np.hypot(x[:2] - x_ref[:2], y[:2] - y_ref[:2]))


def test_stretches_and_the_longest():
    from workbench.sim.metrics import longest_stretch, stretches

    flags = np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], dtype=bool)
    assert stretches(flags) == [(0, 2), (3, 4), (6, 9)]
    assert longest_stretch(flags) == 3 and longest_stretch(flags[3:6]) == 1
    assert stretches(np.zeros(4, dtype=bool)) == [] and longest_stretch(np.zeros(4, bool)) == 0


def test_stopping_distance_on_a_known_deceleration(params):
    """20 m/s until the braking start at 1 s, 5 m/s^2 to 1.25 m/s at 4.75 s, then 1.5 m/s^2 to
    the stop speed 0.5 m/s at 5.25 s (samples of 1/8 s: every time exact): the distance is the
    travelled one (closed form) plus 0.5^2 / (2 * 3.25), the last second's mean deceleration
    being (3.75 - 0.5) / 1; the ideal is 20^2 / (2 mu g) at the friction at the braking start.
    Not stopped, or stopped no later than the braking start, or without deceleration in the last
    second: NaN."""
    from workbench.sim.metrics import STOPPING_METRICS, stopping_metrics

    g = params.vehicle.g
    t = np.arange(43) / 8.0

    def speed_and_path(t, start=1.0, kink=4.75):
        """Speed [m/s] and distance [m] at t: 20 m/s to ``start``, -5 m/s^2 to ``kink``, then
        -1.5 m/s^2."""
        if t <= start:
            return 20.0, 20.0 * t
        d = min(t, kink) - start
        speed, path = 20.0 - 5.0 * d, 20.0 * start + 20.0 * d - 2.5 * d**2
        tau = max(t - kink, 0.0)
        return speed - 1.5 * tau, path + speed * tau - 0.75 * tau**2

    speed, s_path = np.array([speed_and_path(ti) for ti in t]).T
    trace = pd.DataFrame({"t": t, "u_f": speed * np.cos(0.1), "v": speed * np.sin(0.1),
                          "s_path": s_path, "mu_mean": np.where(t <= 1.0, 0.3, 0.25)})  # fmt: skip
    out = stopping_metrics(trace, 1.0, True, g)
    expected = (s_path[-1] - s_path[8]) + 0.5**2 / (2.0 * 3.25)
    assert s_path[-1] - s_path[8] == pytest.approx(40.28125, rel=1e-12)
    assert out["stopping_distance_m"] == pytest.approx(expected, rel=1e-12)
    assert out["stopping_ideal_m"] == pytest.approx(400.0 / (2.0 * 0.3 * g), rel=1e-12)
    assert out["stopping_ratio"] == pytest.approx(expected / (400.0 / (0.6 * g)), rel=1e-12)
    coasting = trace.assign(
        u_f=np.where(t > 4.0, 2.0, trace.u_f), v=np.where(t > 4.0, 0.0, trace.v)
    )
    for args in ((trace, 1.0, False), (trace, float(t[-1]), True), (coasting, 1.0, True)):
        assert np.isnan(stopping_metrics(*args, g)["stopping_distance_m"])
    not_stopped = stopping_metrics(trace, 1.0, False, g)
    assert all(np.isnan(not_stopped[name]) for name in STOPPING_METRICS)
    # samples of 3/8 s: the last second's first sample is 0.75 s before the end (4.5 s), on the
    # gentler slope alone: 1.25 -> 0.125 m/s, 1.5 m/s^2; the rest 0.125^2 / 3
    t = np.arange(15) * 0.375
    speed, s_path = np.array([speed_and_path(ti, start=0.75, kink=4.5) for ti in t]).T
    coarse = pd.DataFrame({"t": t, "u_f": speed, "v": 0.0, "s_path": s_path, "mu_mean": 0.3})
    assert speed[-1] == pytest.approx(0.125, rel=1e-12)
    expected = (s_path[-1] - s_path[2]) + 0.125**2 / 3.0
    out = stopping_metrics(coarse, 0.75, True, g)
    assert out["stopping_distance_m"] == pytest.approx(expected, rel=1e-12)


def test_wheel_metrics_on_known_locks_abs_and_blend_out():
    """The front right locked (|kappa| 0.6) for 10 samples at 10 m/s, then for 30 more from
    sample 60, of which 15 at 15 km/h or faster (15 km/h exactly counts as moving); the front
    left at exactly 0.5 for half the run (not locked); the ECU's logged ABS time and cycles and
    the blend-out energy read at their last logged sample; a wheel without its log, or a run
    without the brake system's layer: NaN."""
    from workbench.sim.metrics import LOCK_SPEED, WHEELS, wheel_metrics

    n, dt = 100, 0.01
    k = np.arange(n)
    u_f = np.where(k < 70, 10.0, np.where(k < 75, LOCK_SPEED, 3.0))
    kappa = {w: np.full(n, -0.1) for w in WHEELS}
    kappa["1r"][(k >= 20) & (k < 30)] = -0.6
    kappa["1r"][(k >= 60) & (k < 90)] = 0.6
    kappa["1l"][k < 50] = -0.5
    trace = pd.DataFrame({"u_f": u_f, "v": 0.0, **{f"kappa_{w}": kappa[w] for w in WHEELS}})
    logged = {}
    for i, w in enumerate(WHEELS):
        time, cycles = np.full(n, np.nan), np.full(n, np.nan)
        time[10:-3], cycles[10:-3] = 0.01 * k[10:-3] * (i + 1), np.floor(k[10:-3] / 20) + i
        logged |= {f"ecu_abs_time_{w}": time, f"ecu_abs_cycles_{w}": cycles}
    blend = np.full(n, np.nan)
    blend[5:-1] = np.linspace(0.0, 750.0, n - 6)
    out = wheel_metrics(trace.assign(**logged, E_blend_out=blend), dt)
    assert out["locked_s_1r"] == pytest.approx(15 * dt) and out["locked_s_1l"] == 0.0
    assert out["locked_s"] == pytest.approx(15 * dt)
    assert out["locked_any_s"] == pytest.approx(30 * dt)
    assert out["abs_s_2l"] == pytest.approx(0.01 * 96 * 4) and out["abs_s"] == out["abs_s_2l"]
    assert out["abs_cycles_1r"] == 4.0 and out["abs_cycles"] == 7.0
    assert out["blend_out_energy_J"] == pytest.approx(750.0)
    one_missing = wheel_metrics(trace.assign(**logged).drop(columns="ecu_abs_time_1l"), dt)
    assert np.isnan(one_missing["abs_s_1l"]) and np.isnan(one_missing["abs_s"])
    assert one_missing["abs_s_1r"] == pytest.approx(0.96) and one_missing["abs_cycles"] == 7.0
    bare = wheel_metrics(trace, dt)
    assert np.isnan(bare["abs_s"]) and np.isnan(bare["abs_cycles"])
    assert np.isnan(bare["blend_out_energy_J"]) and bare["locked_s"] == pytest.approx(15 * dt)
