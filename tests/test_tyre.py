"""Magic Formula tyre: closed forms, peak, friction ellipse, pure-slip limits, SDC identity."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from models.smooth import RATIO_BAND
from models.tyre import MagicFormulaTyre, peak_argument


# per test, not per module (building the expressions takes milliseconds): the mutation
# check maps a test to the model functions it calls, and a module fixture's calls would
# count for the module's first test only (docs/testing.md)
@pytest.fixture
def tyre(params):
    return MagicFormulaTyre(params.tyre)


@pytest.fixture
def fns(tyre):
    return tyre.functions(n=1)


def _closed_form(s, B, C, D, E):
    x = B * s
    return D * np.sin(C * np.arctan(x - E * (x - np.arctan(x))))


def _pure(s, curve, Fz, mu):
    """The pure-slip force [N] of ``curve`` (D = mu Fz, B = K / (C D)) at slip ``s``."""
    return _closed_form(s, curve.K_per_Fz / (curve.C * mu), curve.C, mu * Fz, curve.E)


def forces(fns, kappa, alpha, Fz, mu):
    Fx, Fy = fns["tyre_forces"](kappa, alpha, Fz, mu)
    return float(Fx), float(Fy)


@pytest.mark.parametrize("mu", [0.1, 0.3, 0.8])
def test_pure_slip_equals_closed_form(params, fns, mu):
    lat, lon = params.tyre.lateral, params.tyre.longitudinal
    Fz = 3900.0
    for s in np.linspace(-0.3, 0.3, 61):
        Fx, _ = forces(fns, s, 0.0, Fz, mu)
        _, Fy = forces(fns, 0.0, s, Fz, mu)
        assert Fx == pytest.approx(_pure(s, lon, Fz, mu), rel=1e-12, abs=1e-9)
        assert Fy == pytest.approx(_pure(s, lat, Fz, mu), rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("mu", [0.1, 0.3, 0.8])
@pytest.mark.parametrize("Fz", [1500.0, 4000.0, 7000.0])
def test_peak_equals_mu_Fz_and_slope_is_the_stiffness(params, tyre, fns, mu, Fz):
    kappa_pk, alpha_pk = (float(v) for v in tyre.peak_slips(mu))
    # the peak is a maximum of a dense scan and equals mu Fz
    scan = np.linspace(0.0, 0.5, 2001)
    Fy_scan = np.asarray(fns["tyre_forces"].map(scan.size)(0.0, scan, Fz, mu)[1])
    assert Fy_scan.max() <= mu * Fz * (1 + 1e-12)
    assert forces(fns, 0.0, alpha_pk, Fz, mu)[1] == pytest.approx(mu * Fz, rel=1e-12)
    assert -forces(fns, -kappa_pk, 0.0, Fz, mu)[0] == pytest.approx(mu * Fz, rel=1e-12)
    # cornering / slip stiffness at the origin is K_per_Fz * Fz, independent of mu
    for s_name, curve in (("alpha", params.tyre.lateral), ("kappa", params.tyre.longitudinal)):
        k = ca.SX.sym("k")
        a = ca.SX.sym("a")
        Fx, Fy = tyre.forces(k, a, Fz, mu)
        expr, var = (Fy, a) if s_name == "alpha" else (Fx, k)
        slope = float(ca.Function("d", [k, a], [ca.jacobian(expr, var)])(0, 0))
        assert slope == pytest.approx(curve.K_per_Fz * Fz, rel=1e-12)


def test_peak_argument_solves_the_peak_condition():
    # (1.3, -10): the lowest E the parameter file allows puts the peak below x = 1
    for C, E in [(1.3, -3.0), (1.685, 0.344), (1.193, -1.0862), (1.3, -10.0), (2.0, 1.0)]:
        x = peak_argument(C, E)
        assert C * np.arctan(x - E * (x - np.arctan(x))) == pytest.approx(np.pi / 2, abs=1e-12)


@pytest.mark.parametrize("mu", [0.1, 0.3, 0.8])
def test_combined_forces_stay_inside_friction_ellipse(fns, mu):
    Fz = 4000.0
    k, a = np.meshgrid(np.linspace(-1.0, 1.0, 401), np.linspace(-0.6, 0.6, 301))
    f = fns["tyre_forces"].map(k.size)
    Fx, Fy = (np.asarray(v).ravel() for v in f(k.ravel(), a.ravel(), Fz, mu))
    utilisation = np.hypot(Fx, Fy) / (mu * Fz)
    assert utilisation.max() <= 1.0 + 1e-9


@given(
    kappa=st.floats(-1.0, 1.0),
    alpha=st.floats(-0.5, 0.5),
    mu=st.floats(0.1, 0.9),
)
@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_combined_reduces_to_pure_slip_and_only_reduces(fns, kappa, alpha, mu):
    Fz = 4000.0
    Fx0, _ = forces(fns, kappa, 0.0, Fz, mu)
    _, Fy0 = forces(fns, 0.0, alpha, Fz, mu)
    Fx, Fy = forces(fns, kappa, alpha, Fz, mu)
    # zero other slip -> exactly pure slip; otherwise magnitudes never grow
    assert abs(Fx) <= abs(Fx0) + 1e-9
    assert abs(Fy) <= abs(Fy0) + 1e-9


def test_braking_sign_and_symmetry(fns):
    Fx, Fy = forces(fns, -0.02, 0.03, 4000.0, 0.3)
    assert Fx < 0 and Fy > 0
    Fx_m, Fy_m = forces(fns, 0.02, -0.03, 4000.0, 0.3)
    assert Fx_m == pytest.approx(-Fx, rel=1e-14) and Fy_m == pytest.approx(-Fy, rel=1e-14)


def test_braking_reduces_lateral_force_like_paper_figure_3(fns):
    """Fig. 3: F_y/F_y0 at alpha = 5 deg falls with braking slip."""
    ratios = [
        forces(fns, k, np.radians(5.0), 4000.0, 0.8)[1]
        / forces(fns, 0.0, np.radians(5.0), 4000.0, 0.8)[1]
        for k in (0.0, -0.05, -0.1, -0.2, -0.4)
    ]
    assert ratios[0] == pytest.approx(1.0, abs=1e-15)
    assert all(np.diff(ratios) < 0)
    assert ratios[-1] < 0.5


SLIPS = st.one_of(
    st.floats(-0.5, 0.5),
    st.floats(-1e-5, 1e-5),
    st.sampled_from([0.0, 1e-6, -1e-6, 1e-7, 1e-9, 5e-7]),
)


@given(kappa=SLIPS, alpha=SLIPS, mu=st.floats(0.1, 0.9), Fz=st.floats(500.0, 8000.0))
@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_sdc_identity(fns, kappa, alpha, mu, Fz):
    C_x1, C_x2, C_y1, C_y2 = (float(v) for v in fns["tyre_sdc"](kappa, alpha, Fz, mu))
    Fx, Fy = forces(fns, kappa, alpha, Fz, mu)
    scale = mu * Fz
    assert C_x1 * kappa + C_x2 * alpha == pytest.approx(Fx, rel=1e-9, abs=1e-9 * scale)
    assert C_y1 * kappa + C_y2 * alpha == pytest.approx(Fy, rel=1e-9, abs=1e-9 * scale)
    for c in (C_x1, C_x2, C_y1, C_y2):
        assert np.isfinite(c)


def test_sdc_limits_at_zero_slip_and_continuity(params, fns):
    Fz, mu = 4000.0, 0.3
    at0 = np.array([float(v) for v in fns["tyre_sdc"](0.0, 0.0, Fz, mu)])
    assert at0 == pytest.approx(
        [params.tyre.longitudinal.K_per_Fz * Fz, 0.0, 0.0, params.tyre.lateral.K_per_Fz * Fz],
        abs=1e-9,
    )
    # across the edge of the band where the series replaces the ratio, the coefficients move
    # only by the tiny change of the slip itself: the two branches agree
    edge = RATIO_BAND
    for k_in, a_in, k_out, a_out in (
        (edge * (1 - 1e-9), 0.02, edge * (1 + 1e-9), 0.02),
        (-0.02, edge * (1 - 1e-9), -0.02, edge * (1 + 1e-9)),
    ):
        inside = np.array([float(v) for v in fns["tyre_sdc"](k_in, a_in, Fz, mu)])
        outside = np.array([float(v) for v in fns["tyre_sdc"](k_out, a_out, Fz, mu)])
        assert inside == pytest.approx(outside, rel=1e-8, abs=1e-12)


def _minus_one_over(B, Cw, s):
    """(cos(Cw atan(B s)) - 1) / s in numpy, as -2 sin^2(y / 2) / s (no cancellation)."""
    return -2.0 * np.sin(0.5 * Cw * np.arctan(B * s)) ** 2 / s


@pytest.mark.parametrize("mu", [0.1, 0.3])
def test_series_inside_the_band_equal_the_exact_ratios(params, tyre, fns, mu):
    """Inside |s| < RATIO_BAND the SDC coefficients come from series about s = 0; they equal
    the exact ratios (F_x0 / kappa, F_x0 (G_xa - 1) / alpha, F_y0 (G_yk - 1) / kappa,
    F_y0 / alpha; eqs 27-30) evaluated in numpy to rounding: the series' first dropped term is
    of order (B s)^4 < 1e-14, where a wrong x^2 coefficient shows as (B s)^2, about 1e-8 here.
    The weights' slopes B_xa (of kappa only) and B_yk (of alpha only) are the model's."""
    lon, lat, combined = params.tyre.longitudinal, params.tyre.lateral, params.tyre.combined
    Fz = 4000.0
    for s in (0.999 * RATIO_BAND, -0.4 * RATIO_BAND):
        for kappa, alpha in ((s, 0.03), (-0.02, s)):
            sdc = [float(v) for v in fns["tyre_sdc"](kappa, alpha, Fz, mu)]
            B_xa, B_yk = (float(v) for v in tyre._weight_slopes(kappa, alpha, mu))
            Fx0, Fy0 = _pure(kappa, lon, Fz, mu), _pure(alpha, lat, Fz, mu)
            exact = [
                Fx0 / kappa,
                Fx0 * _minus_one_over(B_xa, combined.rCx1, alpha),
                Fy0 * _minus_one_over(B_yk, combined.rCy1, kappa),
                Fy0 / alpha,
            ]
            np.testing.assert_allclose(sdc, exact, rtol=1e-12)


def _most_braking_holding(fns, Fy_required, Fz, mu, kappa_pk, alpha_pk):
    """max -F_x subject to F_y = Fy_required over braking slips and positive slip angles, by
    SLSQP from a start in the middle of the box: a second solver for ``braking_capacity``."""
    from scipy.optimize import minimize

    def fx(z):
        return forces(fns, z[0], z[1], Fz, mu)[0]

    def fy_gap(z):
        return forces(fns, z[0], z[1], Fz, mu)[1] - Fy_required

    best = minimize(
        fx,
        [-0.5 * kappa_pk, 0.5 * alpha_pk],
        method="SLSQP",
        bounds=[(-3.0 * kappa_pk, 0.0), (0.0, alpha_pk)],
        constraints=[{"type": "eq", "fun": fy_gap}],
        options={"ftol": 1e-12},
    )
    assert best.success and abs(fy_gap(best.x)) < 1e-6 * mu * Fz
    return -best.fun


@pytest.mark.parametrize("mu", [0.1, 0.8])
def test_braking_capacity_is_the_most_braking_that_holds_the_side_force(tyre, fns, mu):
    """With no side force to hold it is the pure-slip peak mu Fz; with more than the lateral
    peak, 0; between, the constrained maximum a second solver finds (the scan's kappa step is
    1 % of the peak slip, where the force is flat to second order: 1e-3 of mu Fz)."""
    Fz = 4000.0
    kappa_pk, alpha_pk = (float(v) for v in tyre.peak_slips(mu))
    assert tyre.braking_capacity(0.0, Fz, mu) == pytest.approx(mu * Fz, rel=1e-4)
    assert tyre.braking_capacity(1.01 * mu * Fz, Fz, mu) == 0.0
    previous = mu * Fz
    for share in (0.3, 0.6, 0.9):
        capacity = tyre.braking_capacity(share * mu * Fz, Fz, mu)
        assert capacity == tyre.braking_capacity(-share * mu * Fz, Fz, mu)  # |F_y| counts
        reference = _most_braking_holding(fns, share * mu * Fz, Fz, mu, kappa_pk, alpha_pk)
        assert capacity == pytest.approx(reference, abs=1e-3 * mu * Fz)
        assert capacity < previous  # each newton of side force held costs braking
        previous = capacity


@pytest.mark.parametrize("mu", [0.1, 0.8])
def test_combined_envelope_is_the_largest_utilisation_over_braking_slips(tyre, fns, mu):
    """At zero slip angle the longitudinal peak, mu Fz, so 1; otherwise the maximum over kappa
    in [-1, 0] of |F| / (mu Fz) that a bounded scalar search finds, at least the pure lateral
    force's share, the same at either sign of alpha and any load (D = mu Fz and B independent
    of Fz). The envelope is a grid's maximum (step h = 5e-4): below a peak of width kappa_pk by
    at most about (h / (2 kappa_pk))^2, 4e-4 at mu 0.1 and 7e-6 at 0.8."""
    from scipy.optimize import minimize_scalar

    kappa_pk, alpha_pk = (float(v) for v in tyre.peak_slips(mu))
    grid = (5e-4 / (2.0 * kappa_pk)) ** 2
    assert tyre.combined_envelope(0.0, mu) == pytest.approx(1.0, abs=grid)
    for alpha in (0.3 * alpha_pk, alpha_pk, 2.0 * alpha_pk):
        envelope = tyre.combined_envelope(alpha, mu)

        def minus_utilisation(kappa, alpha=alpha):
            return -np.hypot(*forces(fns, kappa, alpha, 4000.0, mu)) / (mu * 4000.0)

        kappas = np.linspace(-1.0, 0.0, 201)  # a coarse scan brackets the best, then refine
        k0 = kappas[np.argmin([minus_utilisation(k) for k in kappas])]
        bounds = (max(k0 - 0.005, -1.0), min(k0 + 0.005, 0.0))
        best = minimize_scalar(minus_utilisation, bounds=bounds, method="bounded",
                               options={"xatol": 1e-10})  # fmt: skip
        assert -best.fun - grid <= envelope <= -best.fun + 1e-12
        assert envelope >= -minus_utilisation(0.0) - 1e-12
        assert tyre.combined_envelope(-alpha, mu) == pytest.approx(envelope, rel=1e-12)
        assert tyre.combined_envelope(alpha, mu, Fz=1500.0) == pytest.approx(envelope, rel=1e-12)


def _peak_slip(B, C, E):
    """The slip at which the closed form peaks, by a bounded scalar search."""
    from scipy.optimize import minimize_scalar

    best = minimize_scalar(lambda s: -_closed_form(s, B, C, 1.0, E), bounds=(1e-6, 10.0 / B),
                           method="bounded", options={"xatol": 1e-13})  # fmt: skip
    return best.x


@pytest.mark.parametrize("mu", [0.1, 0.8])
def test_combined_slip_equals_pacejkas_weighting_functions(params, fns, mu):
    """Combined slip, transcribed here from the module's equations (Pacejka 2006, 4.3.2, no
    shifts): F_x = cos(rCx1 atan(B_xa alpha_n)) F_x0, B_xa = rBx1 cos(atan(rBx2 kappa_n)); F_y =
    cos(rCy1 atan(B_yk kappa_n)) F_y0, B_yk = rBy1 cos(atan(rBy2 alpha_n)); the slips
    normalised by the reference tyre's peak slips over this tyre's at mu, each peak found by
    a scalar search on its curve (not the module's peak formula)."""
    lon, lat, c = params.tyre.longitudinal, params.tyre.lateral, params.tyre.combined
    ref = params.tyre.similarity_reference
    Bx, By = lon.K_per_Fz / (lon.C * mu), lat.K_per_Fz / (lat.C * mu)
    kappa_scale = _peak_slip(ref.longitudinal.B, ref.longitudinal.C, ref.longitudinal.E) / (
        _peak_slip(Bx, lon.C, lon.E)
    )
    alpha_scale = _peak_slip(ref.lateral.B, ref.lateral.C, ref.lateral.E) / (
        _peak_slip(By, lat.C, lat.E)
    )
    Fz = 3500.0
    for kappa in (-0.5, -0.08, -0.01, 0.03):
        for alpha in (-0.2, 0.004, 0.05, 0.15):
            kn, an = kappa * kappa_scale, alpha * alpha_scale
            B_xa = c.rBx1 * np.cos(np.arctan(c.rBx2 * kn))
            B_yk = c.rBy1 * np.cos(np.arctan(c.rBy2 * an))
            Fx = np.cos(c.rCx1 * np.arctan(B_xa * an)) * _pure(kappa, lon, Fz, mu)
            Fy = np.cos(c.rCy1 * np.arctan(B_yk * kn)) * _pure(alpha, lat, Fz, mu)
            # a searched peak is found to about sqrt(eps) of its slip (the curve is flat there):
            # 1e-6 of the force, or of mu Fz where a weight is near its zero, covers what that
            # does to the normalised slips
            expected = pytest.approx((Fx, Fy), rel=1e-6, abs=1e-6 * mu * Fz)
            assert forces(fns, kappa, alpha, Fz, mu) == expected
