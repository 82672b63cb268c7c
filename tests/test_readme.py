"""The README's Quick start is exactly two commands, and CI runs its test command verbatim."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def quick_start_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    return [line for block in blocks for line in block.splitlines() if line.strip()]


def test_quick_start_is_two_commands_and_ci_runs_the_test_one():
    commands = quick_start_commands()
    assert len(commands) == 2
    setup_and_run, setup_and_test = commands
    assert "workbench" in setup_and_run and "pytest" in setup_and_test
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert setup_and_test in ci


def test_the_readme_road_example_is_a_valid_list_of_scenarios():
    import yaml

    from workbench.sim.scenarios import Scenario

    text = (ROOT / "README.md").read_text()
    section = text.split("### The road", 1)[1].split("\n### ", 1)[0]
    block = re.findall(r"```yaml\n(.*?)```", section, flags=re.S)[0]
    scenarios = [Scenario.model_validate(s) for s in yaml.safe_load(block)["scenarios"]]
    assert [len(s.road.patches) for s in scenarios] == [1, 1]


def _yaml_blocks(heading: str) -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split(heading, 1)[1].split("\n### ", 1)[0]
    return re.findall(r"```yaml\n(.*?)```", section, flags=re.S)


def test_the_readme_driver_and_manoeuvre_examples_are_valid_scenarios():
    import yaml

    from workbench.sim.scenarios import Scenario

    drivers = yaml.safe_load(_yaml_blocks("### A driver who steers")[0])["scenarios"]
    assert [Scenario.model_validate(s).driver.path.kind for s in drivers] == ["lane", "circle"]
    manoeuvres = yaml.safe_load(_yaml_blocks("### Standard manoeuvres")[0])["scenarios"]
    kinds = [Scenario.model_validate(s).manoeuvre.kind for s in manoeuvres]
    assert kinds == ["iso7975", "sine_with_dwell", "sine_with_dwell", "split_mu", "friction_drop"]


def test_the_module_tables_name_every_module_and_only_modules_that_exist():
    text = (ROOT / "README.md").read_text()
    section = text.split("## What is here", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`((?:models|controllers|workbench)/[a-z_/]+\.py)`", section))
    modules = {
        str(path.relative_to(ROOT))
        for package in ("models", "controllers", "workbench")
        for path in (ROOT / package).rglob("*.py")
        if path.name != "__init__.py"
    }
    assert sorted(modules - named) == [], "modules the README's tables do not name"
    assert sorted(named - modules) == [], "modules the README's tables name that do not exist"
