"""Shared CasADi model of the car: tyre, vehicle, motor, battery, parameters."""
