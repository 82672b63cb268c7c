"""Shared fixtures: the default parameter set and the model built from it, once per session."""

from __future__ import annotations

import pytest

from models.parameters import ModelParams, load_params


@pytest.fixture(scope="session")
def params() -> ModelParams:
    return load_params()


@pytest.fixture(scope="session")
def vehicle(params):
    from models.vehicle import VehicleModel

    return VehicleModel(params)


@pytest.fixture(scope="session")
def plant(vehicle):
    from models.vehicle import plant_functions

    return plant_functions(vehicle)


@pytest.fixture(scope="session")
def step_10ms(plant):
    """Ten 1 ms RK4 steps of the full plant in one call."""
    from models.integration import rk4_step

    return rk4_step(plant.dynamics, 1e-3, substeps=10)
