"""The repository stands alone: no tracked file points to notes outside it, and the docs it
points to exist."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUTSIDE = ("NOTES" + ".md", "TOOLCHAIN" + ".md", "../" + "shared")  # split: this file is tracked


def _tracked() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True)
    return [ROOT / name for name in out.stdout.splitlines() if (ROOT / name).is_file()]


def test_no_tracked_file_names_notes_outside_the_repository():
    offenders = []
    for path in _tracked():
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        offenders += [f"{path.relative_to(ROOT)}: {name}" for name in OUTSIDE if name in text]
    assert not offenders, offenders


def test_every_docs_file_a_tracked_file_names_exists():
    named = set()
    for path in _tracked():
        if path.suffix in (".py", ".md", ".yaml", ".toml"):
            named |= set(re.findall(r"docs/[A-Za-z0-9_\-]+\.md", path.read_text()))
    assert named, "nothing points to docs/"
    missing = sorted(name for name in named if not (ROOT / name).is_file())
    assert not missing, missing


def test_the_study_reference_names_every_key_of_the_schema():
    from workbench.sim.driver import Circle, Lane, PreviewDriver
    from workbench.sim.fmu_plant import PlantFmuConfig, PlantMap
    from workbench.sim.information import Information
    from workbench.sim.manoeuvres import ISO7975, FrictionDrop, SineWithDwellManoeuvre, SplitMu
    from workbench.sim.scenarios import (
        BrakingProfile,
        Patch,
        Scenario,
        SineWithDwell,
        SteeringProfile,
    )
    from workbench.sim.simulator import SimulationSettings
    from workbench.studies.schema import PaperValue, Study, Sweep

    text = (ROOT / "docs" / "studies.md").read_text()
    models = [Study, SimulationSettings, Scenario, SteeringProfile, SineWithDwell, BrakingProfile,
              Patch, PreviewDriver, Lane, Circle, Information, Sweep, PaperValue, ISO7975,
              SineWithDwellManoeuvre, SplitMu, FrictionDrop, PlantFmuConfig, PlantMap]  # fmt: skip
    words = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", text))
    missing = [f"{model.__name__}.{name}" for model in models for name in model.model_fields
               if name not in words]  # fmt: skip
    assert not missing, missing
