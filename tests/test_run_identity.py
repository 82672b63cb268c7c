"""Stored runs keep their ids: the run ids the committed tune tables hold are the ones a RunSpec
computes today, and the identity policy (workbench/studies/identity.py) hashes a field added
after its freeze only where it leaves its default."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import yaml

from controllers.registry import CONTROLLERS
from workbench.search.held_out import held_out_mapping
from workbench.search.tune_file import load_tune
from workbench.sim.simulator import SimulationSettings
from workbench.studies.identity import (
    FROZEN_SIMULATION,
    FROZEN_TUNING,
    simulation_identity,
    tuning_identity,
)
from workbench.studies.load import study_from_mapping

ROOT = Path(__file__).resolve().parents[1]
TUNES = {"tune_paper": "paper.yaml", "tune_paper_utilisation": "paper_utilisation.yaml"}


@pytest.mark.parametrize("name", sorted(TUNES))
def test_every_held_out_run_id_of_the_reference_tunes_is_the_one_computed_today(name):
    """The held-out studies rebuilt from the committed tuned tunings, on the loop the tables
    were computed on (the paper's one 0.1-s lag: results/README.md), make every run id of
    ``held_out.csv``."""
    folder = ROOT / "results" / "reference" / name
    tunings = yaml.safe_load((folder / "tuned_tunings.yaml").read_text())
    loaded = load_tune(ROOT / "studies" / "tune" / TUNES[name])
    held = pd.read_csv(folder / "held_out.csv")
    computed: dict[str, set[str]] = {}
    for entry in loaded.tune.held_out:
        data = held_out_mapping(loaded, entry, tunings)
        data["simulation"] = dict(data.get("simulation") or {}) | {"actuator_tau_s": 0.1}
        study = study_from_mapping(data, ROOT / "studies" / "x.yaml", entry.study)
        computed[Path(entry.study).stem] = {run.run_id for run in study.runs}
    assert set(held.study) == set(computed)
    for study, rows in held.groupby("study"):
        missing = sorted(set(rows.run_id) - computed[str(study)])
        assert not missing, f"{study}: {len(missing)} of {len(rows)} stored ids not computed"


def test_a_field_added_after_the_freeze_enters_the_identity_only_away_from_its_default():
    defaults = CONTROLLERS["nmpc"].tuning().model_dump(mode="json")
    later = sorted(set(defaults) - FROZEN_TUNING["nmpc"])
    assert "move_blocks" in later  # added after the freeze (the condensed QP's blocking)
    at_default = tuning_identity("nmpc", defaults)
    assert set(at_default) == FROZEN_TUNING["nmpc"]
    moved = tuning_identity("nmpc", defaults | {"move_blocks": [4, 4, 4, 4, 4]})
    assert moved == at_default | {"move_blocks": [4, 4, 4, 4, 4]}
    # a frozen field is hashed at its default too: its stored runs named it
    assert tuning_identity("nmpc", defaults)["horizon"] == defaults["horizon"]


def test_every_frozen_field_still_exists_and_the_simulation_follows_the_same_rule():
    for family, frozen in FROZEN_TUNING.items():
        assert frozen <= set(CONTROLLERS[family].tuning.model_fields), family
    settings = SimulationSettings()
    assert set(simulation_identity(settings)) == FROZEN_SIMULATION
    modulated = settings.model_copy(update={"regen_under_abs": "modulate"})
    assert simulation_identity(modulated)["regen_under_abs"] == "modulate"
