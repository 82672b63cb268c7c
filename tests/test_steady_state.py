"""Steady cornering solver: hits the requested lateral acceleration; beyond friction it says so."""

from __future__ import annotations

import numpy as np
import pytest

from models.steady_state import SteadyStateError, SteadyStateSolver


@pytest.fixture(scope="module")
def solver(vehicle, plant):
    return SteadyStateSolver(vehicle, plant)


@pytest.mark.parametrize("a_y", [0.5, 1.7658, -1.7658, 2.6])
def test_lateral_acceleration_is_reached_and_is_steady(solver, plant, a_y):
    mu = 0.3
    s = solver.at_lateral_acceleration(100 / 3.6, a_y, mu)
    assert s.a_y == pytest.approx(a_y, rel=1e-9)
    assert np.sign(s.delta) == np.sign(a_y)
    dx = np.asarray(plant.dynamics(s.x, np.r_[0, 0, 0, 0, -s.drive_torque], s.delta, mu)).ravel()
    assert np.abs(dx[:9]).max() < 1e-8
    assert s.drive_torque > 0  # the steered front tyres drag; the motor holds the speed


def test_beyond_friction_raises_a_clear_error(solver):
    with pytest.raises(SteadyStateError, match="beyond what the tyres hold"):
        solver.at_lateral_acceleration(100 / 3.6, 1.2 * 0.3 * 9.81, 0.3)
