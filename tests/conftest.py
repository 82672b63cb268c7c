"""Shared fixtures: the default parameter set and the model built from it (built once per session)."""

from __future__ import annotations

import pytest

from models.parameters import ModelParams, load_params


@pytest.fixture(scope="session")
def params() -> ModelParams:
    return load_params()
