"""Reduced model z = [u_f, v, r, phi, dphi]: agrees with the full plant at quasi-static slip."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.layout import Input, Reduced
from models.reduced import reduced_functions


@pytest.fixture(scope="module")
def reduced(vehicle):
    return reduced_functions(vehicle)


@pytest.fixture(scope="module")
def wheel_speed_for_slip(vehicle):
    """omega_i that gives slip kappa_i in the plant (inverse of its slip definition)."""
    z, kappa = ca.SX.sym("z", 5), ca.SX.sym("kappa", 4)
    delta = ca.SX.sym("delta")
    u_w = vehicle.wheel_centre_speeds(z, delta)
    omega = (u_w + kappa * ca.sqrt(u_w**2 + vehicle.p.v_eps**2)) / vehicle.p.R
    return ca.Function("omega", [z, kappa, delta], [omega])


@given(
    speed=st.floats(10.0, 35.0),
    ay_frac=st.floats(-0.5, 0.5),
    beta=st.floats(-0.01, 0.01),
    phi=st.floats(-0.02, 0.02),
    dphi=st.floats(-0.05, 0.05),
    torques=st.lists(st.floats(0.0, 120.0), min_size=4, max_size=4),
    M_rb=st.floats(0.0, 300.0),
    delta=st.floats(-0.01, 0.01),
)
@settings(max_examples=60, deadline=None)
def test_reduced_matches_full_model_at_quasi_static_slip(
    vehicle,
    plant,
    reduced,
    wheel_speed_for_slip,
    speed,
    ay_frac,
    beta,
    phi,
    dphi,
    torques,
    M_rb,
    delta,
):
    mu = 0.3
    r = ay_frac * mu * vehicle.p.g / speed
    z = Reduced.vector(u_f=speed, v=beta * speed, r=r, phi=phi, dphi=dphi)
    u = np.r_[torques, M_rb]
    kappa = np.asarray(reduced.slips(z, u, delta, mu)).ravel()
    kappa_peak = float(vehicle.tyre.peak_slips(mu)[0])
    unsaturated = np.abs(kappa) < kappa_peak * (1 - 1e-9)
    omega = np.asarray(wheel_speed_for_slip(z, kappa, delta)).ravel()
    x = np.r_[z, omega, 0.0, 0.0, 0.0]
    dx = np.asarray(plant.dynamics(x, u, delta, mu)).ravel()
    dz = np.asarray(reduced.dynamics(z, u, delta, mu)).ravel()
    # the same chassis equations and tyre forces: the body derivatives agree to rounding
    np.testing.assert_allclose(dx[:5], dz, rtol=1e-9, atol=1e-9)
    # and the slips are quasi-static: each unsaturated wheel decelerates with the car
    domega = dx[5:9]
    np.testing.assert_allclose(
        domega[unsaturated], dz[Reduced.u_f] / vehicle.p.R, rtol=1e-7, atol=1e-7
    )


def test_saturated_wheel_sits_at_peak_slip(vehicle, reduced):
    mu = 0.3
    z = Reduced.vector(u_f=25.0)
    u = Input.vector(M_fr1r=2000.0)  # far beyond mu Fz R on one wheel
    kappa = np.asarray(reduced.slips(z, u, 0.0, mu)).ravel()
    assert kappa[0] == pytest.approx(-float(vehicle.tyre.peak_slips(mu)[0]), rel=1e-12)
    assert np.all(np.abs(kappa[1:]) < 1e-3)


def test_regen_torque_splits_equally_and_has_no_yaw_moment(reduced):
    z = Reduced.vector(u_f=25.0)
    dz = np.asarray(reduced.dynamics(z, Input.vector(M_rb=600.0), 0.0, 0.3)).ravel()
    assert dz[Reduced.u_f] < -0.5
    assert abs(dz[Reduced.r]) < 1e-12 and abs(dz[Reduced.v]) < 1e-12
    kappa = np.asarray(reduced.slips(z, Input.vector(M_rb=600.0), 0.0, 0.3)).ravel()
    assert kappa[0] == pytest.approx(kappa[1], rel=1e-14) and kappa[0] < 0
