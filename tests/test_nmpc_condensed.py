"""The condensed RTI QP (controllers.nmpc.qp_condensed) is the multiple-shooting QP with its
slips and states eliminated: the same step on recorded closed-loop QPs, the same SQP fixed
point, and DAQP and qrqp agree on it."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest
import qpsolvers
from scipy import sparse

from controllers.base import ControlContext, Reference
from controllers.nmpc import KAPPA_SCALE, NMPC, Z_SCALE, NMPCTuning
from controllers.nmpc.ocp import build_ocp
from controllers.nmpc.qp_condensed import (
    NV,
    SLACK_CURVATURE,
    SX_CONDENSING_LIMIT,
    build,
    condensed_data,
)
from controllers.nmpc.qp_ldp import ldp_transform
from controllers.nmpc.step import cold_retry, kkt_function, kkt_residual
from controllers.registry import CONTROLLERS
from models.generated_c import compiled_step, patched
from models.layout import WHEEL_TORQUES
from workbench.sim.scenarios import BrakingProfile, Scenario, SteeringProfile, resolve_driver
from workbench.sim.simulator import SimulationSettings, Simulator

Z = np.array([27.0, -0.35, 0.0636, -0.03, 0.0])  # in the paper's turn, braking starting
REF = Reference(15.0, 0.0062, 1.18, 0.0636, -0.0126, mu=0.3)
HORIZON = 8
TUNING = {"solver": "rti", "horizon": HORIZON, "w_energy": 1.0, "w_yaw": 10.0}


class Recording(NMPC):
    """The NMPC, keeping the (plan, parameters, bounds) of every RTI QP it solves."""

    def _rti(self, x0, par, lbx, ubx):
        self.recorded.append((x0.copy(), par.copy(), lbx.copy(), ubx.copy()))
        return super()._rti(x0, par, lbx, ubx)


def _sizes(nmpc: NMPC) -> tuple[int, ...]:
    """The plan's state, torque, slip and slack sizes, one interval's block and the horizon."""
    plan = nmpc.plan
    return plan.nx, plan.nu, plan.nk, plan.ns, plan.per, plan.horizon


def _short_run(car, nmpc: NMPC):
    """A closed loop braking at 1.72 m/s^2 in the turn, the NMPC at 20 Hz."""
    scenario = Scenario(
        name="s3_short",
        steering=SteeringProfile(t_start=0.2, lateral_accel_fraction=0.6),
        braking=BrakingProfile(t_start=0.6, decel=1.72),
        duration=1.6,
    )
    # on the paper's loop (one actuator lag): the QPs these tests check the algebra on. Under
    # the brake system's ABS the front wheels sit nearer their peak slip, where the eliminated
    # slips' sensitivity to the torques grows without bound (the module docstring of
    # controllers.nmpc.qp_condensed): there DAQP's and Clarabel's slips part by up to 1.8e-8
    # against this test's 1e-8 (measured), at KKT residuals below 1e-8
    simulator = Simulator(car, SimulationSettings(controller_rate_hz=20.0).paper_loop())
    return simulator.run(resolve_driver(car, scenario), nmpc)


@pytest.fixture(scope="module")
def recorded(car):
    """QPs of a closed loop braking at 1.72 m/s^2 in the turn (every fourth sample from the
    braking onset, where the envelopes and the motor limit are active)."""
    nmpc = Recording(car, NMPCTuning(**TUNING))
    nmpc.recorded = []
    result = _short_run(car, nmpc)
    assert result.status == "ok", result.reason
    return nmpc, nmpc.recorded[12::4]


@pytest.fixture(scope="module")
def condensed(car):
    """The NMPC on DAQP (its QP the condensed one)."""
    return NMPC(car, NMPCTuning(**TUNING, qp_solver="daqp"))


def _first_sample(nmpc: NMPC) -> tuple[np.ndarray, ...]:
    """The cold first sample's plan, bounds and parameters at :data:`Z` and :data:`REF`."""
    nx, nu, _, _, per, _ = _sizes(nmpc)
    args = [Z, REF.delta, REF.decel_cmd, REF.r_des, REF.beta_des, REF.charge_power_limit, REF.mu,
            np.zeros(nu), np.zeros(nx + HORIZON * per), 0.0]  # fmt: skip
    _, x, lbx, ubx, par, _ = (np.asarray(v).ravel() for v in nmpc.prepare(*args))
    return x, lbx, ubx, par


def _multiple_shooting_step(
    nmpc: NMPC, x, par, lbx, ubx, blocks=None, slack_blocks=None, hold="absolute"
):
    """The multiple-shooting QP's step by Clarabel (an interior point, independent of the RTI's
    solvers), its regularisation on the motor torque and slips only and the condensed QP's
    curvature on its slacks (the condensed QP has no friction-torque or state variables to
    regularise). ``blocks`` and ``slack_blocks``:
    the move blocks, as equality rows holding each interval's motor torque and slips (slacks)
    after the step at its block's first interval's, or with ``hold`` relative each interval's
    step at its block's first interval's step (only whose are regularised: the condensed QP's
    variables are the first intervals' steps)."""
    qp = nmpc.form.at(x, par, lbx, ubx)
    nx, nu, nk, ns, per, N = _sizes(nmpc)
    eliminated = np.ones(x.size, dtype=bool)
    slacks = np.zeros(x.size, dtype=bool)  # the slacks of the condensed QP's variables
    held = []  # (index in the plan, the index it is held at)

    def firsts(b):
        return np.repeat(np.r_[0, np.cumsum(b)][:-1], b) if b else np.arange(N)

    first_u, first_s = firsts(blocks), firsts(slack_blocks or blocks)
    for k in range(N):
        # the motor torque and the slips (after the four friction torques), then the slacks
        for start, size, first in ((nx + k * per + nu - 1, 1 + nk, first_u[k]),
                                   (nx + k * per + nu + nk, ns, first_s[k])):  # fmt: skip
            eliminated[start : start + size] = first != k
            slacks[start : start + size] = first == k and size == ns
            held += [(i, i - (k - first) * per) for i in range(start, start + size)]
    rho = nmpc.tuning.rti_regularization
    H = qp.H.full() + np.diag((SLACK_CURVATURE - rho) * slacks - rho * eliminated)
    equal_rows = np.zeros((0, x.size))
    equal_to = np.zeros(0)
    for i, j in held:
        if i != j:  # x_i + d_i = x_j + d_j, or relative: d_i = d_j
            row = np.zeros(x.size)
            row[i], row[j] = 1.0, -1.0
            equal_rows = np.vstack([equal_rows, row])
            equal_to = np.r_[equal_to, x[j] - x[i] if hold == "absolute" else 0.0]
    rows = np.vstack([qp.A.full(), np.eye(x.size), equal_rows])
    lower, upper = np.r_[qp.lba, qp.lbd, equal_to], np.r_[qp.uba, qp.ubd, equal_to]
    equal = lower == upper
    above, below = np.isfinite(lower) & ~equal, np.isfinite(upper) & ~equal
    d = qpsolvers.solve_qp(
        sparse.csc_matrix(H), np.asarray(qp.g).ravel(),
        sparse.csc_matrix(np.vstack([rows[below], -rows[above]])),
        np.r_[upper[below], -lower[above]], sparse.csc_matrix(rows[equal]), lower[equal],
        solver="clarabel",
        tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12,
    )  # fmt: skip
    assert d is not None
    return d


def test_the_condensed_qp_has_the_motor_torque_slips_and_slacks_as_variables(condensed):
    qp = condensed.form.data
    # per interval the motor torque, 4 slips, 2 slacks; + the friction-torque bounds' slack
    assert qp.sparsity_out("H").shape == (7 * HORIZON + 1, 7 * HORIZON + 1)
    # per interval: 4 envelope rows, 4 friction-torque bounds (each side a row), the minimum speed
    assert qp.sparsity_out("A").shape == (13 * HORIZON, 7 * HORIZON + 1)


def test_the_least_distance_problem_is_the_condensed_qp_with_its_rows_sparsity_kept(condensed):
    """DAQP solves the condensed QP as its least-distance problem in u = R P y (H = R'R in the
    variables from the last interval's to the first's): each row's nonzeros stay a trailing run
    (R^-1 adds only its own triangle), every row takes the value it has in y, the cost is the
    QP's, and the solver's result is Clarabel's on the QP as given."""
    nmpc = condensed
    x, lbx, ubx, par = _first_sample(nmpc)
    qp = nmpc.form.at(x, par, lbx, ubx)
    order = np.asarray(nmpc.form.ldp_order)
    n, n_v = order.size, HORIZON * NV
    # the last interval's motor torque and slips first, the slacks last
    assert sorted(order) == list(range(n)) and list(order[:NV]) == list(range(n_v - NV, n_v))
    assert list(order[n_v:]) == list(range(n_v, n))
    transform = ldp_transform(qp.H.sparsity(), qp.A.sparsity(), order)
    M, v, lower, upper, R_inv = transform(qp.H, qp.g, qp.A, qp.lba, qp.uba, qp.lbd, qp.ubd)
    # each row of A R^-1 the trailing run from its row of A's first nonzero (reordered), and the
    # bounds' rows R^-1's upper triangle: no fill before a row's first nonzero
    pattern = np.asarray(ca.DM(M.sparsity(), 1).full()) != 0
    rows_of_a = np.asarray(ca.DM(qp.A.sparsity(), 1).full())[:, order] != 0
    firsts = np.r_[np.arange(n), [np.argmax(row) for row in rows_of_a]]
    assert all(rows_of_a.any(axis=1))
    expected = np.arange(n)[None, :] >= firsts[:, None]
    np.testing.assert_array_equal(pattern, expected)
    assert M.nnz() < 0.8 * M.numel()  # fewer multiply-adds than a dense product
    H, g, A = qp.H.full(), np.asarray(qp.g).ravel(), qp.A.full()
    y = np.random.default_rng(0).normal(size=n)
    u = np.linalg.solve(R_inv.full(), y[order])
    np.testing.assert_allclose(M.full() @ u, np.r_[y[order], A @ y], rtol=1e-9, atol=1e-9)
    cost = 0.5 * u @ u + np.asarray(v).ravel() @ u
    assert cost == pytest.approx(0.5 * y @ H @ y + g @ y, rel=1e-9)
    np.testing.assert_array_equal(np.asarray(lower).ravel(), np.r_[qp.lbd[order], qp.lba])
    np.testing.assert_array_equal(np.asarray(upper).ravel(), np.r_[qp.ubd[order], qp.uba])
    result = nmpc.qp(h=qp.H, g=qp.g, a=qp.A, lba=qp.lba, uba=qp.uba, lbx=qp.lbd, ubx=qp.ubd)
    below, above = np.isfinite(qp.uba), np.isfinite(qp.lba)
    reference = qpsolvers.solve_qp(
        sparse.csc_matrix(H), g, sparse.csc_matrix(np.vstack([A[below], -A[above]])),
        np.r_[qp.uba[below], -qp.lba[above]], lb=qp.lbd, ub=qp.ubd, solver="clarabel",
        tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12,
    )  # fmt: skip
    np.testing.assert_allclose(np.asarray(result["x"]).ravel(), reference, atol=1e-6)


@pytest.mark.slow  # ~1.5 min: a closed loop, two NMPCs compiled, Clarabel on 5 QPs
def test_on_recorded_closed_loop_qps_the_condensed_step_is_the_multiple_shooting_step(
    recorded, condensed
):
    """DAQP's condensed step maps back to the torques, slips and states of the multiple-shooting
    step (Clarabel's), on every recorded QP. (qrqp on the condensed QP was checked here too,
    where its result passed the KKT test: 2 of these 5 before the slacks' curvature, none
    since; it is no route of the NMPC.)"""
    ms, qps = recorded
    nmpc = condensed
    nx, nu, nk, _, per, N = _sizes(ms)
    assert len(qps) >= 4
    braking = 0
    for x, par, lbx, ubx in qps:
        want = _multiple_shooting_step(ms, x, par, lbx, ubx)[nx:].reshape(N, per)
        qp = nmpc.form.at(x, par, lbx, ubx)
        sol = nmpc.qp(h=qp.H, g=qp.g, a=qp.A, lba=qp.lba, uba=qp.uba, lbx=qp.lbd, ubx=qp.ubd)
        y = np.asarray(sol["x"]).ravel()
        residual = float(nmpc.kkt(qp.H, qp.A, qp.g, y, sol["lam_x"], sol["lam_a"], qp.lba,
                                  qp.uba, qp.lbd, qp.ubd))  # fmt: skip
        assert residual < 1e-8  # against gradients up to the slip slack's 1e3
        got = (qp.S @ y + qp.c)[nx:].reshape(N, per)
        for part, scale, atol in (
            (slice(0, nu), 1.0, 1e-6),  # torques [kN m]
            (slice(nu, nu + nk), KAPPA_SCALE, 1e-8),  # slips
            (slice(per - nx, per), Z_SCALE, 1e-7),
        ):  # states [SI]
            np.testing.assert_allclose(got[:, part] * scale, want[:, part] * scale, atol=atol)
        braking += bool(np.abs(x[nx : nx + nu] + want[0, :nu]).max() > 0.05)
    assert braking >= 2  # the QPs compared are braking ones


@pytest.mark.slow  # ~1 min each: a closed loop (shared), a blocked NMPC compiled, Clarabel on 5 QPs
@pytest.mark.parametrize("hold", ["absolute", "relative"])
def test_the_move_blocked_step_is_the_multiple_shooting_step_with_its_moves_held(
    recorded, car, hold
):
    """With move (and slack) blocks, DAQP's condensed step maps back to the multiple-shooting
    step whose torques and slacks are held (equality rows) over each block, on every recorded
    QP; the plan's values inside a block differ before the step (the shift moves the blocks),
    so the blocking holds the step's result (absolute) or the step itself (relative)."""
    ms, qps = recorded
    blocks, slack_blocks = (1, 2, 2, 3), (3, 5)
    nmpc = NMPC(car, NMPCTuning(**TUNING, qp_solver="daqp", move_blocks=blocks,
                                slack_blocks=slack_blocks, block_hold=hold))  # fmt: skip
    n_y = 5 * len(blocks) + 2 * len(slack_blocks) + 1
    assert nmpc.form.data.sparsity_out("H").shape == (n_y, n_y)
    nx, nu, nk, ns, per, N = _sizes(ms)
    moved = 0
    for x, par, lbx, ubx in qps:
        want = _multiple_shooting_step(ms, x, par, lbx, ubx, blocks, slack_blocks, hold)
        qp = nmpc.form.at(x, par, lbx, ubx)
        sol = nmpc.qp(h=qp.H, g=qp.g, a=qp.A, lba=qp.lba, uba=qp.uba, lbx=qp.lbd, ubx=qp.ubd)
        y = np.asarray(sol["x"]).ravel()
        got = qp.S @ y + qp.c
        scale = np.r_[Z_SCALE, np.tile(np.r_[np.ones(nu), np.full(nk, KAPPA_SCALE),
                                             np.ones(ns), Z_SCALE], N)]  # fmt: skip
        # to 1e-5 (kN m, scaled slips, SI states): DAQP's primal tolerance (1e-6 on its rows,
        # each scaled to unit norm) leaves a friction-torque row violated by up to ~1e-6 kN m,
        # and with it one block's motor torque 4e-6 kN m and the speed 1.4e-6 m/s from
        # Clarabel's (measured)
        np.testing.assert_allclose(got * scale, want * scale, atol=1e-5)
        # held in block 2: the motor torque and the slips (the friction torques follow the
        # state); the slacks over intervals 3 to 7
        after = (x + got if hold == "absolute" else got)[nx:].reshape(N, per)
        held = slice(nu - 1, nu + nk)
        np.testing.assert_allclose(after[2, held], after[1, held], atol=1e-12)
        slacks = slice(nu + nk, nu + nk + ns)
        np.testing.assert_allclose(after[7, slacks], after[3, slacks], atol=1e-12)
        moved += bool(np.abs(x[nx + per : nx + 2 * per] - x[nx + 2 * per : nx + 3 * per])[held]
                      .max() > 1e-3)  # fmt: skip
    assert moved >= 1  # a plan whose values inside a block differed before the step


def test_the_condensing_in_sx_is_the_condensing_in_mx_and_mx_beyond_its_limit(car):
    """The QP's data condensed scalar by scalar (SX, what the C runs) equal the sparse matrix
    products' (MX) on a plan away from any fixed point, every output, nonzero by nonzero and
    pattern by pattern; a condensing too large for straight-line C is built in MX."""
    tu = CONTROLLERS["nmpc"].preset("energy_rti_condensed").model_copy(update={"horizon": 8})
    ocp = build_ocp(car, tu)
    sx, mx = condensed_data(ocp, tu, ca.SX), condensed_data(ocp, tu, ca.MX)
    assert sx.is_a("SXFunction") and mx.is_a("MXFunction")
    rng = np.random.default_rng(3)
    # each interval: torques [kN m], slips and slacks (scaled), the next state (scaled)
    interval = np.r_[0.3, 0.3, 0.2, 0.2, 0.4, 0.2, 0.2, 0.1, 0.1, 0.0, 0.0, Z / Z_SCALE]
    w = np.r_[Z / Z_SCALE, np.tile(interval, tu.horizon)]
    w = w + rng.normal(scale=0.05, size=w.size)
    par = np.r_[REF.delta, REF.decel_cmd, REF.r_des, 0.0, REF.mu, 0.1, 0.1, 0.2, 0.2, 0.3]
    lbx, ubx = w - 1.0, w + 1.0
    for name, a, b in zip(sx.name_out(), sx(w, par, lbx, ubx), mx(w, par, lbx, ubx),
                          strict=True):  # fmt: skip
        assert a.sparsity() == b.sparsity(), name
        a, b = np.array(a.nonzeros()), np.array(b.nonzeros())
        finite = np.isfinite(b)  # the bounds' infinite sides
        np.testing.assert_array_equal(a[~finite], b[~finite], err_msg=name)
        scale = max(1.0, float(np.abs(b[finite]).max(initial=0.0)))
        np.testing.assert_allclose(a[finite], b[finite], rtol=0, atol=1e-12 * scale,
                                   err_msg=name)  # fmt: skip
    # every one of 20 intervals free: 103 variables, past the limit
    free = tu.model_copy(update={"horizon": 20, "move_blocks": None, "slack_blocks": None})
    free_ocp = build_ocp(car, free)
    assert condensed_data(free_ocp, free, ca.SX).n_instructions() > SX_CONDENSING_LIMIT
    assert build(free_ocp, free).data.is_a("MXFunction")
    assert build(ocp, tu).data.is_a("SXFunction")


def test_move_blocks_end_at_the_horizon_and_need_the_condensed_qp():
    """The last block is lengthened or cut to end at the horizon (a horizon tuned with the
    blocks kept); the slacks follow the moves unless given; ipopt, which would ignore the
    blocks, and the RTI on the whole QP refuse them (and what a block holds)."""
    blocked = {"solver": "rti", "qp_solver": "daqp", "move_blocks": (1, 1, 1, 1, 1, 1, 6, 8)}
    assert NMPCTuning(**blocked, horizon=30).blocks("move_blocks") == (1,) * 6 + (6, 18)
    assert NMPCTuning(**blocked, horizon=10).blocks("move_blocks") == (1,) * 6 + (4,)
    assert NMPCTuning(**blocked, horizon=10).blocks("slack_blocks") == (1,) * 6 + (4,)
    assert NMPCTuning(**blocked, slack_blocks=(20,), horizon=12).blocks("slack_blocks") == (12,)
    assert NMPCTuning(solver="rti", horizon=3).blocks("move_blocks") == (1, 1, 1)
    with pytest.raises(ValueError, match="solver 'ipopt' reads none of the real-time"):
        NMPCTuning(**blocked | {"solver": "ipopt"})
    with pytest.raises(ValueError, match="qp_solver 'qrqp' solves the whole QP"):
        NMPCTuning(**blocked | {"qp_solver": "qrqp"})
    with pytest.raises(ValueError, match="block_hold 'relative' would be ignored"):
        NMPCTuning(solver="rti", block_hold="relative")


def test_the_condensed_rti_iterated_to_convergence_is_the_multiple_shooting_fixed_point(car):
    """The SQP's fixed point is the KKT point of the OCP, whatever the QP's form."""
    plans = {}
    for solver in ("qrqp", "daqp"):  # the whole QP, the condensed one
        nmpc = NMPC(car, NMPCTuning(**TUNING | {"horizon": 5}, qp_solver=solver,
                                    rti_iterations=40))  # fmt: skip
        nmpc.reset(ControlContext(0.05))
        command = nmpc.step(REF.t, Z, REF)
        assert command.status == "ok" and command.stats["sqp_steps"] < 40
        plans[solver] = nmpc.x_prev
    np.testing.assert_allclose(plans["daqp"], plans["qrqp"], atol=1e-8)


@pytest.mark.slow  # ~40 s: two blocked NMPCs compiled, two closed loops
def test_the_condensed_route_runs_its_c_warm_started_and_within_its_iteration_limit(car):
    """The Python controller runs the C step (DAQP warm started from the previous multipliers):
    its closed loop is the cold plugin's (every sample re-solved cold from the same QP data
    gives the same plan to 1e-7); with a limit of one iteration the run completes and every
    warm sample falls back (DAQP's first iteration cannot finish), counted, and restarts: the
    next sample is a cold start (its solver without the limit), which succeeds."""
    tuning = NMPCTuning(**TUNING, qp_solver="daqp", move_blocks=(1, 1, 2, 4))
    nmpc = NMPC(car, tuning)
    result = _short_run(car, nmpc)
    assert result.status == "ok" and nmpc.failures == 0
    args, out = nmpc.last_call
    cold = [np.asarray(v).ravel() for v in nmpc.rti_step(*args)]  # CasADi's plugin, cold
    np.testing.assert_allclose(out[1], cold[1], atol=1e-7)  # the plan
    limited = NMPC(car, tuning.model_copy(update={"qp_max_iter": 1}))
    assert "p.settings.iter_limit = 1;" in patched_step_source(limited)
    result = _short_run(car, limited)
    assert result.status == "ok"
    statuses = result.controller_status  # one per sample
    assert statuses[0] == "ok" and limited.failures == statuses.count("fallback")
    # every warm sample falls back, every cold one (the next) succeeds
    assert all(b == ("ok" if a == "fallback" else "fallback")
               for a, b in itertools.pairwise(statuses))  # fmt: skip


def patched_step_source(nmpc: NMPC) -> str:
    """The C the controller compiles for its step."""
    judged, limits, _ = nmpc._c_fixes()
    cg = ca.CodeGenerator("step.c")
    cg.add(nmpc.rti_step)
    return patched(cg.dump(), judged, limits)


def test_friction_torque_bounds_that_cannot_be_met_are_met_to_the_least_violation(condensed):
    """The condensed QP's friction-torque bounds are soft (an exact penalty on one slack): where
    they can be met the slack is zero; where they cannot (here interval 0's rear-right slip held
    at zero, so the wheel rolls freely and its equation leaves it almost no torque, while its
    friction torque is required to be at least 0.5 kN m), the hard-bounded QP is infeasible
    (Clarabel says so) and the soft one's slack is the least violation: the torque it plans is
    the bound less the slack, and the slip stays where it is held."""
    nmpc = condensed
    nx, nu, *_ = _sizes(nmpc)
    nmpc.reset(ControlContext(0.05))
    x, lbx, ubx, par = _first_sample(nmpc)
    n_y = nmpc.form.data.sparsity_out("H").size1()

    def solve(lbx, ubx):
        qp = nmpc.form.at(x, par, lbx, ubx)
        sol = nmpc.qp(h=qp.H, g=qp.g, a=qp.A, lba=qp.lba, uba=qp.uba, lbx=qp.lbd, ubx=qp.ubd)
        assert nmpc.qp.stats()["success"]
        y = np.asarray(sol["x"]).ravel()
        return qp, y, x + qp.S @ y + qp.c

    _, y, _ = solve(lbx, ubx)
    assert y[-1] == pytest.approx(0.0, abs=1e-9)  # met: no slack
    lbx, ubx = lbx.copy(), ubx.copy()
    torque, slip = nx + 2, nx + nu + 2  # interval 0's rear-right friction torque and slip
    lbx[slip] = ubx[slip] = 0.0
    lbx[torque] = 0.5  # [kN m]
    qp, y, plan = solve(lbx, ubx)
    sigma = y[-1]
    assert sigma > 0.4
    assert plan[torque] == pytest.approx(lbx[torque] - sigma, abs=1e-6)
    assert plan[slip] == pytest.approx(0.0, abs=1e-12)
    # the same QP with hard friction-torque bounds (the slack held at zero) has no solution
    A = qp.A.full()
    fixed = np.zeros(n_y)
    fixed[-1] = 1.0
    finite_lo, finite_hi = np.isfinite(qp.lba), np.isfinite(qp.uba)
    with pytest.warns(UserWarning, match="PrimalInfeasible"):
        hard = qpsolvers.solve_qp(
            sparse.csc_matrix(qp.H.full()), np.asarray(qp.g).ravel(),
            sparse.csc_matrix(np.vstack([A[finite_hi], -A[finite_lo]])),
            np.r_[qp.uba[finite_hi], -qp.lba[finite_lo]], sparse.csc_matrix(fixed[None, :]),
            np.zeros(1), lb=np.maximum(qp.lbd, -1e20), ub=np.minimum(qp.ubd, 1e20),
            solver="clarabel",
        )  # fmt: skip
    assert hard is None


def test_beyond_the_roads_friction_each_wheel_is_commanded_what_its_planned_slip_carries(car):
    """A demand far beyond the road (9 m/s^2 from 100 km/h on mu 0.1, the first sample, every
    wheel rolling freely): the condensed step's slips stay within the pure-slip peak, and each
    wheel's command is the torque its wheel equation gives at its planned slip (residual 0), so
    within what the road carries at that wheel (R mu Fz, plus the wheel's own inertia), the
    motor's share no more than the front wheels carry (no friction torque below zero). The
    QP's step alone (its plan before the friction torques are re-evaluated at its slips, the
    tyre linearised at zero slip) asks some wheel for more than that."""
    tuning = NMPCTuning(**CONTROLLERS["nmpc"].presets["energy_rti_condensed"])
    nmpc = NMPC(car, tuning)
    nmpc.reset(ControlContext(0.05))
    z, mu = np.array([27.78, 0.0, 0.0, 0.0, 0.0]), 0.1
    reference = Reference(1.0, 0.0, 9.0, 0.0, mu=mu)
    command = nmpc.step(reference.t, z, reference)
    assert command.status == "ok"
    p = car.params.vehicle
    peak = float(car.vehicle.tyre.peak_slips(mu)[0])

    def wheel_torques_and_envelope(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        plan = nmpc.plan
        kappa = x[plan.kappa(0)] * KAPPA_SCALE
        u = x[plan.u(0)]
        residual, du, _ = (np.asarray(v).ravel() for v in nmpc.ocp.point(z, u, kappa, 0.0, mu))
        forces = car.vehicle.tyre_forces(ca.DM(z), ca.DM(kappa), 0.0, mu)
        Fz = np.asarray(ca.evalf(forces.Fz)).ravel()
        carried = p.R * mu * Fz + p.I_w * abs(du[0]) / p.R  # [N m]
        return WHEEL_TORQUES @ (u * 1e3), carried, residual

    x = nmpc.x_prev
    assert np.all(np.abs(x[nmpc.plan.kappa(0)] * KAPPA_SCALE) <= peak * (1 + 1e-9))
    torques, carried, residual = wheel_torques_and_envelope(x)
    np.testing.assert_allclose(residual, 0.0, atol=1e-9)  # [kN m]
    assert np.all(torques <= carried * (1 + 1e-9)) and torques.sum() > 0.5 * carried.sum()
    assert np.all(x[nmpc.plan.u(0)] >= 0.0) and x[nmpc.plan.u(0)][4] > 0.0
    np.testing.assert_allclose(command.torques, x[nmpc.plan.u(0)] * 1e3, atol=1e-6)
    # the QP's step without the re-evaluation, from the same sample
    args = [z, 0.0, 9.0, 0.0, 0.0, np.inf, mu, np.zeros(5), np.zeros(x.size), 0.0]
    _, x0, lbx, ubx, par, _ = (np.asarray(v).ravel() for v in nmpc.prepare(*args))
    qp = nmpc.form.at(x0, par, lbx, ubx)
    sol = nmpc.qp(h=qp.H, g=qp.g, a=qp.A, lba=qp.lba, uba=qp.uba, lbx=qp.lbd, ubx=qp.ubd)
    linearised = x0 + qp.S @ np.asarray(sol["x"]).ravel() + qp.c
    np.testing.assert_allclose(linearised[nmpc.plan.kappa(0)], x[nmpc.plan.kappa(0)], atol=1e-9)
    assert np.any(wheel_torques_and_envelope(linearised)[0] > 1.5 * carried)


@pytest.mark.slow  # ~70 s: two condensed NMPCs compiled (with and without the limit)
def test_a_slip_step_limit_bounds_every_planned_slips_step(car):
    """``slip_step_limit`` is the condensed QP's trust region: from a wheel rolling freely, with a
    demand beyond the road (9 m/s^2 on mu 0.3), every block's slip moves by at most the limit in
    one sample, where without it the first block's slips step to the peak at once."""
    presets = CONTROLLERS["nmpc"].presets["energy_rti_condensed"]
    z, mu = np.array([27.78, 0.0, 0.0, 0.0, 0.0]), 0.3
    args = [z, 0.0, 9.0, 0.0, 0.0, np.inf, mu, np.zeros(5), None, 0.0]
    steps = {}
    for limit in (None, 0.01):
        nmpc = NMPC(car, NMPCTuning(**presets | {"slip_step_limit": limit}))
        args[8] = np.zeros(nmpc.plan.size)
        _, x0, lbx, ubx, par, _ = (np.asarray(v).ravel() for v in nmpc.prepare(*args))
        qp = nmpc.form.at(x0, par, lbx, ubx)
        sol = nmpc.qp(h=qp.H, g=qp.g, a=qp.A, lba=qp.lba, uba=qp.uba, lbx=qp.lbd, ubx=qp.ubd)
        assert nmpc.qp.stats()["success"]
        step = qp.S @ np.asarray(sol["x"]).ravel() + qp.c  # the whole plan's
        kappa = np.array([step[nmpc.plan.kappa(k)] for k in range(nmpc.plan.horizon)])
        steps[limit] = np.abs(kappa * KAPPA_SCALE).max(axis=1)  # per interval [-]
    peak = float(car.vehicle.tyre.peak_slips(mu)[0])
    assert np.all(steps[0.01] <= 0.01 + 1e-9) and steps[0.01].max() > 0.009
    assert steps[None][0] > 0.9 * peak > 0.01


def test_the_cold_retry_solves_again_from_no_multipliers_in_the_packages_c(condensed):
    """A warm-started QP whose result fails the KKT test is solved again in the same sample from
    no initial multipliers (DAQP from an empty working set), in the C the package compiles:
    given a failure and misleading multipliers (every constraint marked active), the compiled
    retry returns the cold solve and its KKT residual; not failed, it returns the first result
    and residual untouched."""
    nmpc = condensed
    x, lbx, ubx, par = _first_sample(nmpc)
    qp = nmpc.form.at(x, par, lbx, ubx)
    data = [qp.H, qp.g, qp.A, qp.lba, qp.uba, qp.lbd, qp.ubd]
    cold = nmpc.qp(*data, ca.DM(), ca.DM(), ca.DM(), ca.DM(), ca.DM())
    n, m = qp.lbd.size, qp.lba.size
    misleading = [ca.DM.ones(n), -ca.DM.ones(m)]  # lam_x0, lam_a0
    judged, limits, libraries = nmpc._c_fixes()
    retry = compiled_step(
        cold_retry(nmpc.qp, nmpc.kkt), judged, limits, libraries, optimisation="-O0"
    )
    first = [np.full(n, 7.0), np.full(m, 7.0), np.full(n, 7.0), 3.0]  # x, lam_a, lam_x, residual
    again = retry(1, *data, ca.DM(), *misleading, ca.DM(), ca.DM(), *first)
    np.testing.assert_allclose(*(np.asarray(v).ravel() for v in (again[0], cold[0])), atol=1e-9)
    names = nmpc.qp.name_out()
    residual = kkt_residual(*data[:3], cold[names.index("x")], cold[names.index("lam_x")],
                            cold[names.index("lam_a")], *data[3:])  # fmt: skip
    assert float(again[3]) == pytest.approx(float(residual), abs=1e-12) and float(again[3]) < 1e-6
    kept = retry(0, *data, ca.DM(), *misleading, ca.DM(), ca.DM(), *first)
    assert all(np.all(np.asarray(k).ravel() == f) for k, f in zip(kept, first, strict=True))


def test_a_plan_outside_the_models_domain_falls_back_in_the_packages_c(condensed):
    """A shifted plan with a NaN in it (the plan left the model's domain) gives NaN QP data:
    the step the package compiles counts them and falls back, holding the previous command,
    and the next sample starts cold and solves again. A count by ``v != v`` never failed a
    step (CasADi simplifies the comparison to 0): straight-line braking at 9 m/s^2 on mu 0.3,
    the condensed NMPC accepted zero torques from 2 m/s on, to the end of the run."""
    nmpc = condensed
    nmpc.reset(ControlContext(0.05))
    first = nmpc.step(0.0, Z, REF)
    assert first.status == "ok" and np.all(first.torques > 0)
    assert nmpc.x_prev is not None
    # a predicted lateral speed (the shift's clip to its bounds, -inf and inf, passes it on as
    # an infinity, which the model's data turn into NaN)
    nmpc.x_prev[nmpc.plan.z_next(3).start + 1] = np.nan
    held = nmpc.step(0.05, Z, REF)
    assert held.status == "fallback" and held.stats["fallback"] == 1.0
    np.testing.assert_array_equal(held.torques, first.torques)
    assert nmpc.x_prev is None  # restarted: the next sample is cold
    again = nmpc.step(0.1, Z, REF)
    assert again.status == "ok" and np.all(np.isfinite(again.torques))


def test_the_kkt_test_the_step_runs_is_infinite_where_the_result_has_a_nan():
    """The KKT test as the step runs it (an SX Function) fails a result with a NaN in it (fmax
    passes NaN over, so without the count the residual would be the finite rest's), and
    measures a finite one."""
    H, A = ca.DM([[2.0]]), ca.DM([[1.0]])
    kkt = kkt_function(H.sparsity(), A.sparsity())
    bounds = [-10.0, 10.0, -10.0, 10.0]  # min d^2 - 2 d subject to -10 <= d <= 10, twice
    assert float(kkt(H, A, -2.0, 1.0, 0.0, 0.0, *bounds)) == 0.0
    for d, lam in ((np.nan, 0.0), (1.0, np.nan)):
        assert float(kkt(H, A, -2.0, d, lam, 0.0, *bounds)) == np.inf
