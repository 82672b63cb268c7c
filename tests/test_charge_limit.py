"""The battery's charge-power limit, carried by the reference, bounds the motor torque."""

from __future__ import annotations

import pytest

from controllers.base import ControlContext, Reference
from controllers.sdre import SDRE, SDRETuning
from controllers.two_stage import TwoStage, TwoStageTuning
from models.layout import Input, Reduced


@pytest.mark.parametrize("make", [lambda car: SDRE(car, SDRETuning()),
                                  lambda car: TwoStage(car, TwoStageTuning())])  # fmt: skip
def test_motor_torque_stays_within_the_charge_power_limit(car, make):
    z = Reduced.vector(u_f=27.0)
    omega = 27.0 / car.params.vehicle.R
    free = make(car)
    free.reset(ControlContext(0.01))
    unlimited = free.step(15.0, z, Reference(15.0, 0.0, 1.18, 0.0, mu=0.3)).torques[Input.M_rb]
    capped = make(car)
    capped.reset(ControlContext(0.01))
    limit_W = 5000.0
    torques = capped.step(15.0, z, Reference(15.0, 0.0, 1.18, 0.0, 0.0, limit_W, mu=0.3)).torques
    assert unlimited * omega > 2 * limit_W  # the cap is binding here
    assert torques[Input.M_rb] * omega <= limit_W * (1 + 1e-6)
    assert torques[: Input.M_rb].sum() > 0  # friction takes over
