"""SDRE: SDC identity, the Riccati solvers, the linear limit, penalties and hard bounds."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controllers.base import ControlContext, Reference
from controllers.riccati import are_residual, care_reference, is_hurwitz, kleinman
from controllers.sdre import SDRE, SDRETuning
from models.layout import Input, Reduced
from models.sdc import absorb_w, sdc_function


@pytest.fixture(scope="module")
def sdc(vehicle):
    return sdc_function(vehicle)


TORQUES = st.one_of(st.floats(0.0, 1e-3), st.floats(0.0, 200.0))


@given(
    speed=st.floats(12.0, 35.0),
    v=st.floats(-0.5, 0.5),
    r=st.floats(-0.15, 0.15),
    phi=st.floats(-0.03, 0.03),
    dphi=st.floats(-0.1, 0.1),
    torques=st.lists(TORQUES, min_size=5, max_size=5),
    delta=st.floats(-0.01, 0.01),
)
@settings(max_examples=150, deadline=None)
def test_sdc_identity(vehicle, car, sdc, speed, v, r, phi, dphi, torques, delta):
    mu = 0.3
    z = Reduced.vector(u_f=speed, v=v, r=r, phi=phi, dphi=dphi)
    u = np.array(torques)
    kappa = np.asarray(car.reduced.slips(z, u, delta, mu)).ravel()
    peak = float(vehicle.tyre.peak_slips(mu)[0])
    # a wheel at its peak slip: the quasi-static force is capped, not linear in u
    assume(not np.any(np.abs(kappa) >= peak * (1 - 1e-9)))
    A, B, w, _, _ = (np.asarray(x) for x in sdc(z, u, delta, mu))
    f = np.asarray(car.reduced.dynamics(z, u, delta, mu)).ravel()
    scale = np.abs(f).max() + 1e-3
    np.testing.assert_allclose(A @ z + B @ u + w.ravel(), f, rtol=1e-9, atol=1e-9 * scale)
    np.testing.assert_allclose(absorb_w(A, w, z) @ z + B @ u, f, rtol=1e-9, atol=1e-9 * scale)


def test_braking_left_wheels_gives_a_left_yaw_column(sdc):
    """B carries the direct yaw moment of left/right force differences (docs/modelling.md)."""
    z = Reduced.vector(u_f=25.0)
    B = np.asarray(sdc(z, np.zeros(5), 0.0, 0.3)[1])
    assert B[Reduced.r, Input.M_fr1l] > 0 > B[Reduced.r, Input.M_fr1r]
    assert B[Reduced.r, Input.M_fr2l] > 0 > B[Reduced.r, Input.M_fr2r]
    assert abs(B[Reduced.r, Input.M_rb]) < 1e-12  # equal split, straight: no yaw moment
    assert np.all(B[Reduced.u_f] < 0)


def _paper_state(car, sdc):
    z = Reduced.vector(u_f=27.0, v=-0.35, r=0.0636, phi=-0.03)
    A, B, _, _, _ = (np.asarray(x) for x in sdc(z, np.r_[50, 50, 60, 60, 400.0], 0.0062, 0.3))
    Q = np.diag([1.0, 0.01, 32.8, 3.28, 0.0])
    R = np.diag([1.0, 1.0, 1.0, 1.0, 0.05])
    return A, B * 1000.0, Q, R


def test_kleinman_matches_slicot_care_and_solves_the_are(car, sdc):
    A, B, Q, R = _paper_state(car, sdc)
    reference = care_reference(A, B, Q, R)
    cold = kleinman(A, B, Q, R, None, iterations=5)
    assert cold.restarted  # no previous P: one direct solve to start
    warm = kleinman(A, B, Q, R, 1.1 * reference, iterations=5)
    assert not warm.restarted
    for sol in (cold, warm):
        assert sol.residual < 1e-8
        np.testing.assert_allclose(sol.P, reference, rtol=1e-8, atol=1e-8 * np.abs(reference).max())
    assert are_residual(A, B, Q, R, reference) < 1e-8


def test_kleinman_tracks_a_slowly_varying_sequence_within_two_iterations(car, sdc):
    P = None
    for k in range(30):
        z = Reduced.vector(u_f=27.0 - 0.05 * k, v=-0.35, r=0.0636 - 0.0005 * k, phi=-0.03)
        A, B, _, _, _ = (np.asarray(x) for x in sdc(z, np.r_[50, 50, 60, 60, 400.0], 0.0062, 0.3))
        Q, R = np.diag([1.0, 0.01, 32.8, 3.28, 0.0]), np.diag([1.0, 1.0, 1.0, 1.0, 0.05])
        sol = kleinman(A, B * 1000, Q, R, P, iterations=2)
        assert sol.restarted == (k == 0)
        assert sol.residual < 1e-8
        P = sol.P


def test_near_the_linear_operating_point_sdre_gain_is_the_lqr_gain(car):
    """Straight running: the SDC matrices are the Jacobians, so SDRE = LQR of the linearisation."""
    import casadi as ca

    z0 = Reduced.vector(u_f=25.0)
    zs, us = ca.SX.sym("z", 5), ca.SX.sym("u", 5)
    f = car.reduced.dynamics(zs, us, 0.0, 0.3)
    jac = ca.Function("linearised", [zs, us], [ca.jacobian(f, zs), ca.jacobian(f, us)])
    A_lin, B_lin = (np.asarray(m) for m in jac(z0, np.zeros(5)))
    off = {"rho": 0.0, "sigma": 1.0}
    tuning = SDRETuning(Q=(1.0, 0.01, 0.01, 0.001, 0.0), motor_penalty=off, tyre_penalty=off,
                        yaw_penalty={"rho": 0.0, "sigma": 1.0},
                        sideslip_penalty={"rho": 0.0, "sigma": 1.0})  # fmt: skip
    sdre = SDRE(car, tuning)
    sdre.reset(ControlContext(0.01))
    K, _, point = sdre.gain(z0, Reference(0.0, 0.0, 0.0, 0.0, mu=0.3))
    np.testing.assert_allclose(point["A"], A_lin, rtol=1e-9, atol=1e-12)
    K_lqr, _, _ = control.lqr(A_lin, B_lin * 1000.0, sdre.Q, sdre.R)
    np.testing.assert_allclose(K, K_lqr, rtol=1e-6, atol=1e-9)


def test_motor_near_its_limit_shifts_braking_to_friction(car):
    sdre = SDRE(car, SDRETuning())
    z = Reduced.vector(u_f=27.0, v=-0.35, r=0.0636, phi=-0.03)
    reference = Reference(15.0, 0.0062, 1.18, 0.0636, -0.0126, mu=0.3)
    limit = float(car.powertrain.regen_limit(27.0 / car.params.vehicle.R))
    shares = []
    for fraction in (0.5, 0.8, 0.9, 0.95, 0.99, 1.0):
        sdre.reset(ControlContext(0.01))
        sdre.u_prev = np.r_[20.0, 20.0, 20.0, 20.0, fraction * limit]
        torques = sdre.step(15.0, z, reference).torques
        assert np.all(torques >= 0) and torques[Input.M_rb] <= limit * (1 + 1e-12)
        shares.append(torques[:4].sum() / torques.sum())
    assert np.all(np.diff(shares) > 0), shares
    assert shares[-1] > 2 * shares[0]


def test_closed_loop_is_hurwitz_and_bounds_hold_along_a_paper_run(car, simulator):
    from workbench.sim.scenarios import BrakingProfile, Scenario, SteeringProfile, resolve_driver

    scenario = Scenario(
        name="s2",
        steering=SteeringProfile(t_start=0.5, lateral_accel_fraction=0.6),
        braking=BrakingProfile(t_start=2.0, decel=1.18),
        duration=5.0,
    )
    driver = resolve_driver(car, scenario)
    sdre = SDRE(car, SDRETuning())
    result = simulator.run(driver, sdre)
    assert result.status == "ok", result.reason
    tr = result.trace
    # every step's warm-started Kleinman (3 iterations) solved its ARE; the largest
    # residuals (~1e-8) come where braking starts and the target jumps
    assert tr.stat_riccati_residual.dropna().max() < 1e-6
    assert tr.stat_riccati_residual.dropna().median() < 1e-10
    assert tr.stat_riccati_restart.dropna().sum() == 1  # only the very first step starts cold
    assert np.all(tr.M_rb_cmd.dropna() <= tr.motor_limit[tr.M_rb_cmd.notna()] * (1 + 1e-9))
    assert np.all(tr[[f"{n}_cmd" for n in Input.names()]].dropna().to_numpy() >= 0)
    probe = SDRE(car, SDRETuning(kleinman_iterations=20))
    probe.reset(ControlContext(0.01))
    for i in range(0, len(tr) - 1, 25):
        row = tr.iloc[i]
        z = row[list(Reduced.names())].to_numpy(dtype=float)
        probe.u_prev = row[[f"{n}_cmd" for n in Input.names()]].to_numpy(dtype=float)
        reference = Reference(row.t, row.delta, row.decel_cmd, row.r_des, row.beta_ref, mu=0.3)
        K, sol, point = probe.gain(z, reference)
        probe.P = sol.P
        assert is_hurwitz(point["A"] - point["B"] @ K)


@pytest.mark.parametrize("tuning_Q", [(1.0, 0.01, 0.01, 0.001, 0.0), (1.0, 0.01, 10.0, 1.0, 0.0)])
@pytest.mark.parametrize("decel", [0.58, 1.18, 1.72])
def test_steady_target_is_the_bounded_qp_optimum(car, tuning_Q, decel):
    """The fixed-pass active set against Clarabel on the same bounded, equality-constrained QP
    (the regularisations aside, which the tolerance covers); the bounds are set low enough that
    the motor's is active in every case."""
    import casadi as ca
    import qpsolvers
    import scipy.sparse as sp

    from controllers.sdre_law import steady_target_expression

    sdre = SDRE(car, SDRETuning(Q=tuning_Q))
    sdre.reset(ControlContext(0.01))
    sdre.u_prev = np.r_[50.0, 50.0, 60.0, 60.0, 300.0]
    z = Reduced.vector(u_f=27.0, v=-0.35, r=0.0636, phi=-0.03)
    pt = sdre.operating_point(z, Reference(15.0, 0.0062, decel, 0.0636, -0.0126, mu=0.3))
    z_des = np.r_[27.0, -0.34, 0.0636, -0.03, 0.0]
    upper = np.r_[0.3, 0.3, 0.3, 0.3, 0.25]  # kN m: low, so that bounds become active
    args = [pt[k] for k in ("A", "B", "w", "q", "r")] + [z, z_des, decel, upper]
    z_s, u_s = (np.asarray(v).ravel() for v in ca.Function(
        "target", [], list(steady_target_expression(*(ca.DM(a) for a in args))))()
        .values())  # fmt: skip
    A, B, w, q, r = (np.asarray(pt[k]) for k in ("A", "B", "w", "q", "r"))
    q, r = q.ravel(), r.ravel()
    G = np.hstack([A[:, 1:], B])
    c = -w.ravel() - A[:, 0] * z[0]
    c[0] -= decel
    d = np.r_[q[1:] + 1e-6, r]
    y_des = np.r_[z_des[1:], np.zeros(5)]
    lb = np.r_[np.full(4, -1e6), np.zeros(5)]
    ub = np.r_[np.full(4, 1e6), upper]
    P = sp.csc_matrix(np.diag(2 * d))
    y = qpsolvers.solve_qp(P, -2 * d * y_des, A=sp.csc_matrix(G), b=c, lb=lb, ub=ub,
                           solver="clarabel", tol_gap_abs=1e-11, tol_gap_rel=1e-11)  # fmt: skip
    assert y is not None
    np.testing.assert_allclose(u_s, y[4:], atol=1e-6)
    np.testing.assert_allclose(z_s[1:], y[:4], atol=1e-6)
    assert u_s[Input.M_rb] == pytest.approx(upper[Input.M_rb], abs=1e-9)


def test_warm_started_slips_are_the_quasi_static_slips_along_a_run(car, simulator):
    """The step's 3 Newton steps from the previous sample's slips land where 10 cold ones do."""
    from workbench.sim.scenarios import BrakingProfile, Scenario, SteeringProfile, resolve_driver

    scenario = Scenario(
        name="s3",
        steering=SteeringProfile(t_start=0.5, lateral_accel_fraction=0.6),
        braking=BrakingProfile(t_start=1.5, ramp_s=0.5, decel=1.72),
        duration=3.0,
    )
    sdre = SDRE(car, SDRETuning())
    calls = []

    class Probe:
        def reset(self, context):
            sdre.reset(context)

        def step(self, t, z, reference):
            command = sdre.step(t, z, reference)
            if sdre.last_call is not None:
                calls.append(sdre.last_call)
            return command

    assert simulator.run(resolve_driver(car, scenario), Probe()).status == "ok"
    worst = 0.0
    for args, out in calls[::10]:
        z, u_prev = args[0], args[1]
        cold = np.asarray(car.reduced.slips(z, u_prev, args[4], args[5])).ravel()
        worst = max(worst, float(np.max(np.abs(out[2].ravel() - cold))))
    assert len(calls) > 250 and worst < 1e-7, worst
