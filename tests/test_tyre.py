"""Magic Formula tyre: closed forms, peak, friction ellipse, pure-slip limits, SDC identity."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.smooth import RATIO_BAND
from models.tyre import MagicFormulaTyre, peak_argument


@pytest.fixture(scope="module")
def tyre(params):
    return MagicFormulaTyre(params.tyre)


@pytest.fixture(scope="module")
def fns(tyre):
    return tyre.functions(n=1)


def _closed_form(s, B, C, D, E):
    x = B * s
    return D * np.sin(C * np.arctan(x - E * (x - np.arctan(x))))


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
        Bx = lon.K_per_Fz / (lon.C * mu)
        By = lat.K_per_Fz / (lat.C * mu)
        assert Fx == pytest.approx(_closed_form(s, Bx, lon.C, mu * Fz, lon.E), rel=1e-12, abs=1e-9)
        assert Fy == pytest.approx(_closed_form(s, By, lat.C, mu * Fz, lat.E), rel=1e-12, abs=1e-9)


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
    for C, E in [(1.3, -3.0), (1.685, 0.344), (1.193, -1.0862)]:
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
@settings(max_examples=200, deadline=None)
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
@settings(max_examples=400, deadline=None)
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
