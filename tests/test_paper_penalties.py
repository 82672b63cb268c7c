"""The paper's own penalty constants (eqs 36-37): the barrier in its form w = 1 / (h^2 + sigma^2)
(rho = 1) on R of the motor torque, the motor's boundary within the front axle's friction, and
the fit files that free the penalties' widths."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from controllers.base import ControlContext, Reference
from controllers.sdre import SDRE, Penalty, SDRETuning
from controllers.sdre_law import front_friction_limit
from models.layout import Input, Reduced
from models.sdc import sdc_function
from workbench.search.fit_load import load_fit

ROOT = Path(__file__).resolve().parents[1]
OFF = Penalty(rho=0.0, sigma=0.01)
Z = Reduced.vector(u_f=27.0, v=-0.35, r=0.0636, phi=-0.03)


def _point(car, tuning: SDRETuning, u_prev: np.ndarray, mu: float = 0.3) -> dict:
    sdre = SDRE(car, tuning)
    sdre.reset(ControlContext(0.01))
    sdre.u_prev = u_prev
    return sdre.operating_point(Z, Reference(15.0, 0.0062, 1.18, 0.0636, -0.0126, mu=mu))


@pytest.mark.parametrize("h", [0.05, 0.3, 1.0])  # kN m below the motor's limit
def test_the_paper_form_adds_one_over_h_squared_plus_sigma_squared_to_R_of_the_motor(car, h):
    paper = SDRETuning(motor_penalty=Penalty(rho=1.0, sigma=0.05), tyre_penalty=OFF)
    limit = _point(car, paper, np.zeros(5))["limit"].item()  # the map's: z and the battery only
    u_prev = np.r_[20.0, 20.0, 20.0, 20.0, limit - h * paper.torque_unit]
    r = _point(car, paper, u_prev)["r"].ravel()
    assert r[Input.M_rb] == pytest.approx(paper.R[Input.M_rb] + 1.0 / (h**2 + 0.05**2), rel=1e-12)
    assert r[:4] == pytest.approx(np.array(paper.R[:4]), rel=1e-15)  # the tyres' penalty is off
    off = SDRETuning(motor_penalty=OFF, tyre_penalty=OFF)
    assert _point(car, off, u_prev)["r"].ravel()[Input.M_rb] == paper.R[Input.M_rb]


@pytest.mark.parametrize("mu", [0.1, 0.3, 1.0])
def test_the_front_friction_boundary_is_twice_the_weaker_front_wheel_within_the_map(car, mu):
    """Each front wheel carries half the motor's torque, so the axle takes twice the smaller
    friction-ellipse capacity (computed here from the SDC's loads and lateral forces); on low
    friction in the turn that is below the motor map's limit, on high friction the map's."""
    tuning = SDRETuning(motor_boundary="front_friction")
    u_prev = np.r_[20.0, 20.0, 20.0, 20.0, 500.0]
    limit = _point(car, tuning, u_prev, mu)["limit"].item()
    map_limit = _point(car, SDRETuning(), u_prev, mu)["limit"].item()
    sdc = sdc_function(car.vehicle, tuning.slip_newton_steps)
    _, _, _, Fz, Fy, _ = (np.asarray(v).ravel() for v in sdc(Z, u_prev, 0.0062, mu, np.zeros(4)))
    capacity = car.params.vehicle.R * np.sqrt(np.maximum((mu * Fz) ** 2 - Fy**2, 0.0))
    assert limit == pytest.approx(min(map_limit, 2.0 * min(capacity[0], capacity[1])), rel=1e-9)
    assert limit <= map_limit
    if mu == 0.1:
        assert limit < 0.8 * map_limit  # the front tyres bind before the motor does
    if mu == 1.0:
        assert limit == pytest.approx(map_limit)


def test_front_friction_limit_takes_the_weaker_wheel():
    cap = ca.DM([700.0, 300.0, 900.0, 900.0])
    assert float(front_friction_limit(1000.0, cap)) == pytest.approx(600.0)
    assert float(front_friction_limit(500.0, cap)) == pytest.approx(500.0)


@pytest.mark.parametrize("boundary", ["", "_front"])
def test_the_penalty_fits_extend_the_paper_fit_and_hold_out_what_their_names_say(boundary):
    base = load_fit(ROOT / "studies" / "fits" / f"paper_penalties{boundary}.yaml")
    assert base.names == ["steering", "motor_sigma", "tyre_sigma", "yaw_sigma", "sideslip_sigma"]
    assert all(p.scale == "log" for n, p in base.fit.parameters.items() if n != "steering")
    want = "front_friction" if boundary else "map"
    for spec in base.specs(base.start()):  # every SDRE row plays the paper's form
        if spec.controller == "sdre":
            assert spec.tuning["motor_boundary"] == want
            for penalty in ("motor", "tyre", "yaw", "sideslip"):
                assert spec.tuning[f"{penalty}_penalty"]["rho"] == 1.0
    # the paper fit's car unknowns stay at the study's values
    paper = load_fit(ROOT / "studies" / "fits" / "paper.yaml")
    assert base.study.path == paper.study.path and base.rows == paper.rows
    for name, held in (("q2", "Q1"), ("holdout_q2", "Q2")):
        fit = load_fit(ROOT / "studies" / "fits" / f"paper_penalties{boundary}_{name}.yaml")
        assert fit.names == base.names
        assert {r.tuning for r in fit.rows if r.held_out} == {held}
        assert {r.tuning for r in fit.rows if not r.held_out} == {"Q1", "Q2"} - {held}


@pytest.mark.parametrize(
    ("name", "boundary", "held"),
    [("rho", "map", None), ("rho_front", "front_friction", None), ("rho_holdout_q2", "map", "Q2")],
)
def test_the_rho_fits_free_the_torque_penalties_scale_their_base_fixes(name, boundary, held):
    fit = load_fit(ROOT / "studies" / "fits" / f"paper_penalties_{name}.yaml")
    assert fit.names[-2:] == ["motor_rho", "tyre_rho"]
    assert {r.tuning for r in fit.rows if r.held_out} == ({held} if held else set())
    assert "tuning.motor_penalty.rho" not in fit.fit.fixed
    assert fit.fit.fixed["tuning.yaw_penalty.rho"] == 1.0
    values = {**fit.start(), "motor_rho": 3e-4, "tyre_rho": 2e-3}
    for spec in fit.specs(values):
        if spec.controller == "sdre":
            assert spec.tuning["motor_penalty"]["rho"] == 3e-4
            assert spec.tuning["tyre_penalty"]["rho"] == 2e-3
            assert spec.tuning["yaw_penalty"]["rho"] == spec.tuning["sideslip_penalty"]["rho"] == 1
            assert spec.tuning["motor_boundary"] == boundary
