"""Combined-slip Magic Formula tyre (paper eqs 18-23, read as in docs/modelling.md), SDC form.

Pure slip ``F_0(s) = D sin(C atan(B s - E (B s - atan(B s))))`` with ``D = mu Fz`` and
``B = K / (C D)``, the slip stiffness ``K`` proportional to ``Fz``. Combined slip multiplies by
Pacejka's cosine weighting functions (2006, 4.3.2, without shifts)::

    F_x = G_xa(kappa, alpha) F_x0(kappa),   G_xa = cos(rCx1 atan(B_xa alpha_n)),
                                             B_xa = rBx1 cos(atan(rBx2 kappa_n))
    F_y = G_yk(kappa, alpha) F_y0(alpha),   G_yk = cos(rCy1 atan(B_yk kappa_n)),
                                             B_yk = rBy1 cos(atan(rBy2 alpha_n))

with slips normalised to the reference tyre's peak slips (similarity method, ``tyre.yaml``).
Units: slips dimensionless (kappa) and rad (alpha), loads and forces N. Signs as in
``models.layout``: braking kappa < 0 gives F_x < 0; alpha > 0 gives F_y > 0. Every function works
element-wise on CasADi vectors, so one call serves the four wheels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from models.parameters import MagicFormulaCurve, ReferenceCurve, TyreParams
from models.smooth import Expr, ratio_with_limit


def peak_argument(C: float, E: float) -> float:
    """The x = B s at which D sin(C atan(x - E (x - atan x))) peaks (C atan(...) = pi/2)."""
    target = math.tan(math.pi / (2.0 * C))
    return brentq(lambda x: x - E * (x - math.atan(x)) - target, 1e-9, 1e3, xtol=1e-14)


def _mf(x: Expr, C: float, E: float) -> Expr:
    return ca.sin(C * ca.atan(x - E * (x - ca.atan(x))))


def _mf_series_over_x(x: Expr, C: float, E: float) -> Expr:
    """sin(C atan(x - E (x - atan x))) / x to O(x^4) about x = 0."""
    return C - (C * (1.0 + E) / 3.0 + C**3 / 6.0) * x * x


def _cos_weight(B: Expr, Cw: float, s: Expr) -> Expr:
    return ca.cos(Cw * ca.atan(B * s))


def _cos_weight_minus_one_over_s(B: Expr, Cw: float, s: Expr) -> Expr:
    """(cos(Cw atan(B s)) - 1) / s, with its series about s = 0 (B treated as independent of s).

    cos(y) - 1 is evaluated as -2 sin^2(y/2), which has no cancellation at small y.
    """
    series = -0.5 * Cw**2 * B**2 * s + (Cw**2 / 3.0 + Cw**4 / 24.0) * B**4 * s**3
    half = ca.sin(0.5 * Cw * ca.atan(B * s))
    return ratio_with_limit(-2.0 * half * half, s, series)


@dataclass(frozen=True)
class _Curve:
    """One pure-slip curve: shape, curvature, slip stiffness per load, normalised peak argument."""

    C: float
    E: float
    K_per_Fz: float
    x_peak: float

    @classmethod
    def from_params(cls, p: MagicFormulaCurve) -> _Curve:
        return cls(p.C, p.E, p.K_per_Fz, peak_argument(p.C, p.E))

    def B(self, mu: Expr) -> Expr:
        return self.K_per_Fz / (self.C * mu)

    def peak_slip(self, mu: Expr) -> Expr:
        return self.x_peak / self.B(mu)

    def force(self, s: Expr, Fz: Expr, mu: Expr) -> Expr:
        return mu * Fz * _mf(self.B(mu) * s, self.C, self.E)

    def force_over_slip(self, s: Expr, Fz: Expr, mu: Expr) -> Expr:
        """F_0(s) / s, equal to the slip stiffness K = B C D at s = 0."""
        B = self.B(mu)
        x = B * s
        series = mu * Fz * B * _mf_series_over_x(x, self.C, self.E)
        return ratio_with_limit(self.force(s, Fz, mu), s, series)


def _reference_peak_slip(p: ReferenceCurve) -> float:
    return peak_argument(p.C, p.E) / p.B


class MagicFormulaTyre:
    """The paper's tyre, built from :class:`TyreParams`. All methods return CasADi expressions."""

    def __init__(self, params: TyreParams) -> None:
        self.params = params
        self.lon = _Curve.from_params(params.longitudinal)
        self.lat = _Curve.from_params(params.lateral)
        self.kappa_peak_ref = _reference_peak_slip(params.similarity_reference.longitudinal)
        self.alpha_peak_ref = _reference_peak_slip(params.similarity_reference.lateral)

    # -- pure slip ---------------------------------------------------------------------------
    def pure_longitudinal(self, kappa: Expr, Fz: Expr, mu: Expr) -> Expr:
        """F_x0(kappa) [N], eq (21)."""
        return self.lon.force(kappa, Fz, mu)

    def pure_lateral(self, alpha: Expr, Fz: Expr, mu: Expr) -> Expr:
        """F_y0(alpha) [N], eq (18)."""
        return self.lat.force(alpha, Fz, mu)

    def peak_slips(self, mu: Expr) -> tuple[Expr, Expr]:
        """(kappa, alpha) at which the pure-slip forces peak at mu Fz."""
        return self.lon.peak_slip(mu), self.lat.peak_slip(mu)

    # -- combined slip -----------------------------------------------------------------------
    def _weight_slopes(self, kappa: Expr, alpha: Expr, mu: Expr) -> tuple[Expr, Expr]:
        """B of G_xa as a function of alpha, and B of G_yk as a function of kappa (unnormalised)."""
        c = self.params.combined
        s_kappa = self.kappa_peak_ref / self.lon.peak_slip(mu)
        s_alpha = self.alpha_peak_ref / self.lat.peak_slip(mu)
        B_xa = c.rBx1 * ca.cos(ca.atan(c.rBx2 * s_kappa * kappa)) * s_alpha
        B_yk = c.rBy1 * ca.cos(ca.atan(c.rBy2 * s_alpha * alpha)) * s_kappa
        return B_xa, B_yk

    def weights(self, kappa: Expr, alpha: Expr, mu: Expr) -> tuple[Expr, Expr]:
        """Weighting functions (G_xa, G_yk), 1 at pure slip."""
        c = self.params.combined
        B_xa, B_yk = self._weight_slopes(kappa, alpha, mu)
        return _cos_weight(B_xa, c.rCx1, alpha), _cos_weight(B_yk, c.rCy1, kappa)

    def forces(self, kappa: Expr, alpha: Expr, Fz: Expr, mu: Expr) -> tuple[Expr, Expr]:
        """Combined-slip (F_x, F_y) [N] in wheel axes, eqs (22)-(23)."""
        G_xa, G_yk = self.weights(kappa, alpha, mu)
        return G_xa * self.pure_longitudinal(kappa, Fz, mu), G_yk * self.pure_lateral(alpha, Fz, mu)

    # -- state-dependent coefficients (eqs 25-30) ---------------------------------------------
    def sdc_coefficients(
        self, kappa: Expr, alpha: Expr, Fz: Expr, mu: Expr
    ) -> tuple[Expr, Expr, Expr, Expr]:
        """(C_x1, C_x2, C_y1, C_y2): F_x = C_x1 kappa + C_x2 alpha, F_y = C_y1 kappa + C_y2 alpha.

        The paper's numerical procedure: C_x1 = F_x(kappa, 0)/kappa (27), C_x2 from (28);
        C_y2 = F_y(0, alpha)/alpha (29), C_y1 from (30) with F_y0 for the printed F_x0 (a typo). At
        zero slip the limits are used: C_x1 -> K_x, C_y2 -> K_y, C_x2 -> 0, C_y1 -> 0.
        """
        c = self.params.combined
        B_xa, B_yk = self._weight_slopes(kappa, alpha, mu)
        C_x1 = self.lon.force_over_slip(kappa, Fz, mu)
        C_y2 = self.lat.force_over_slip(alpha, Fz, mu)
        C_x2 = self.pure_longitudinal(kappa, Fz, mu) * _cos_weight_minus_one_over_s(
            B_xa, c.rCx1, alpha
        )
        C_y1 = self.pure_lateral(alpha, Fz, mu) * _cos_weight_minus_one_over_s(B_yk, c.rCy1, kappa)
        return C_x1, C_x2, C_y1, C_y2

    # -- what is left for braking --------------------------------------------------------------
    def braking_capacity(self, Fy_required: float, Fz: float, mu: float) -> float:
        """Largest braking force |F_x| [N] while the tyre still carries ``Fy_required`` [N].

        Scans the braking slip; at each slip the slip angle that holds ``Fy_required`` is solved
        for (the lateral force rises monotonically up to its peak). 0 if it cannot be held.
        """
        k, a = ca.SX.sym("kappa"), ca.SX.sym("alpha")
        Fx, Fy = self.forces(k, a, Fz, mu)
        f = ca.Function("f", [k, a], [Fx, Fy])
        alpha_max = float(self.lat.peak_slip(mu))
        best = 0.0
        for kappa in np.linspace(0.0, -3.0 * float(self.lon.peak_slip(mu)), 301):
            if float(f(kappa, alpha_max)[1]) < abs(Fy_required):
                break  # braking harder only takes more lateral force away
            alpha = brentq(lambda s, k=kappa: float(f(k, s)[1]) - abs(Fy_required), 0.0, alpha_max)
            best = max(best, -float(f(kappa, alpha)[0]))
        return best

    def combined_envelope(self, alpha: float, mu: float, Fz: float = 4000.0) -> float:
        """Largest sqrt(F_x^2 + F_y^2) / (mu Fz) over braking slips at slip angle ``alpha``."""
        k = ca.SX.sym("kappa")
        Fx, Fy = self.forces(k, alpha, Fz, mu)
        f = ca.Function("utilisation", [k], [ca.sqrt(Fx**2 + Fy**2) / (mu * Fz)]).map(2001)
        return float(np.max(np.asarray(f(np.linspace(-1.0, 0.0, 2001)))))

    # -- CasADi Functions --------------------------------------------------------------------
    def functions(self, n: int = 4) -> dict[str, ca.Function]:
        """``tyre_forces`` and ``tyre_sdc`` on n wheels: (kappa[n], alpha[n], Fz[n], mu) -> ..."""
        kappa, alpha, Fz = (ca.SX.sym(name, n) for name in ("kappa", "alpha", "Fz"))
        mu = ca.SX.sym("mu")
        args, names = [kappa, alpha, Fz, mu], ["kappa", "alpha", "Fz", "mu"]
        return {
            "tyre_forces": ca.Function(
                "tyre_forces", args, list(self.forces(kappa, alpha, Fz, mu)), names, ["Fx", "Fy"]
            ),
            "tyre_sdc": ca.Function(
                "tyre_sdc",
                args,
                list(self.sdc_coefficients(kappa, alpha, Fz, mu)),
                names,
                ["C_x1", "C_x2", "C_y1", "C_y2"],
            ),
        }
