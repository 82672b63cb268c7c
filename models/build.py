"""The shared model, built once from a parameter set: every Function the rest of the code uses."""

from __future__ import annotations

from dataclasses import dataclass

from models.parameters import ModelParams, load_params
from models.powertrain import PowertrainFunctions, powertrain_functions
from models.reduced import ReducedFunctions, reduced_functions
from models.vehicle import PlantFunctions, VehicleModel, plant_functions


@dataclass(frozen=True)
class CarModel:
    """Vehicle expressions plus the CasADi Functions of plant, reduced model and powertrain."""

    params: ModelParams
    vehicle: VehicleModel
    plant: PlantFunctions
    reduced: ReducedFunctions
    powertrain: PowertrainFunctions


def build_model(params: ModelParams | None = None) -> CarModel:
    """Build the shared model from ``params`` (default: the paper's car, ``load_params()``)."""
    params = params or load_params()
    vehicle = VehicleModel(params)
    return CarModel(
        params=params,
        vehicle=vehicle,
        plant=plant_functions(vehicle),
        reduced=reduced_functions(vehicle),
        powertrain=powertrain_functions(params),
    )
