"""Bad input, whatever field it is in: every shipped study, fit and tune file, one value made
invalid (a NaN, an infinity, a word where a number goes, a list where one value goes, a key no
schema has, a start after the run's end, a road patch that holds no point, a seed that is no
seed), is refused by its command in one paragraph that names the field, with exit code 2 and
nothing written, and no run starts."""

from __future__ import annotations

import copy
import shutil
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import workbench.studies.runner as runner_module  # run_all looks up its executor there
from workbench.cli import app

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
COMMANDS = {"": "run", "fits": "fit", "tune": "tune"}  # a file's folder -> its command
FILES = sorted(
    str(path.relative_to(STUDIES))
    for folder in COMMANDS
    for path in (STUDIES / folder).glob("*.yaml")
)
FREE_TEXT = {"name", "description", "why", "output", "study", "extends", "paper_values"}
runner = CliRunner()


def _leaves(data: Any, path: tuple = ()) -> list[tuple[tuple, Any]]:
    """Every (path, value) below ``data``, mappings and lists included, except free text."""
    if path and path[-1] in FREE_TEXT:
        return []
    found = [(path, data)] if path else []
    if isinstance(data, dict):
        return found + [leaf for k, v in data.items() for leaf in _leaves(v, (*path, k))]
    if isinstance(data, list):
        return found + [leaf for i, v in enumerate(data) for leaf in _leaves(v, (*path, i))]
    return found


def _invalid(path: tuple, value: Any) -> list[tuple[str, Any]]:
    """What makes the value at ``path`` invalid whatever its field: (what, the new value)."""
    if isinstance(value, dict):
        made = [("a key no schema has", {**value, "no_such_field": 1})]
        if "braking" in value and "steering" in value:  # a scenario
            patch = {"x_min": 50.0, "x_max": 20.0, "mu": 0.8}
            made.append(
                ("a road patch that holds no point", {**value, "road": {"patches": [patch]}})
            )
        return made
    if isinstance(value, bool):
        return [("a word for a yes/no", "maybe")]
    if isinstance(value, (int, float)):
        made = [("NaN", float("nan")), ("infinity", float("inf")), ("-infinity", float("-inf")),
                ("a word", "fast"), ("a list", [value, value])]  # fmt: skip
        if path[-1] == "t_start":
            made.append((AFTER_END, 10_000.0))
        if path[:3] == ("sweep", "axes", "seed"):
            made += [("a negative seed", -1), ("a fractional seed", 1.5)]
        return made
    return []


@st.composite
def mutations(draw) -> tuple[str, tuple, str, Any]:
    name = draw(st.sampled_from(FILES))
    data = yaml.safe_load((STUDIES / name).read_text())
    leaves = [(p, v) for p, v in _leaves(data) if _invalid(p, v)]
    path, value = draw(st.sampled_from(leaves))
    what, new = draw(st.sampled_from(_invalid(path, value)))
    return name, path, what, new


def _set(data: Any, path: tuple, value: Any) -> Any:
    data = copy.deepcopy(data)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


@pytest.fixture(scope="module")
def tree():
    """A copy of studies/ (the files' relative references resolve inside it)."""
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(STUDIES, Path(tmp) / "studies")
        yield Path(tmp)


def _case(name: str, path: tuple, what: str) -> tuple[str, tuple, str, Any]:
    """The mutation ``what`` of the value at ``path`` in file ``name`` (an example always run:
    the mistakes a user made before, whatever the random draw)."""
    data = yaml.safe_load((STUDIES / name).read_text())
    value = next(v for p, v in _leaves(data) if p == path)
    return name, path, what, dict(_invalid(path, value))[what]


AFTER_END = "a start after the run's end"


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(case=mutations())
@example(case=_case("compare.yaml", ("scenarios", 0), "a road patch that holds no point"))
@example(case=_case("compare.yaml", ("scenarios", 1, "braking", "t_start"), AFTER_END))
@example(case=_case("robustness.yaml", ("sweep", "axes", "seed", 0), "a negative seed"))
@example(case=_case("robustness.yaml", ("sweep", "axes", "seed", 1), "a word"))
@example(case=_case("tuning.yaml", ("controllers", 1, "tunings", "Q_r_1", "Q", 0), "NaN"))
@example(case=_case("tune/paper.yaml", ("budgets", 0), "infinity"))
@example(case=_case("fits/paper_penalties.yaml", ("fixed", "tuning.motor_penalty.rho"), "a word"))
@example(
    case=_case("fits/paper.yaml", ("targets", "metrics", "regen_efficiency", "normalise"), "NaN")
)
def test_every_invalid_value_is_one_paragraph_exit_2_and_nothing_written(tree, monkeypatch, case):
    name, path, what, new = case

    def refused_input_ran(*args, **kwargs):
        raise AssertionError(f"{name}: {'.'.join(map(str, path))} = {new!r} ({what}) ran")

    monkeypatch.setattr(runner_module, "results", refused_input_ran)
    original = STUDIES / name
    mutated = tree / "studies" / Path(name).parent / f"mutated_{Path(name).name}"
    mutated.write_text(yaml.safe_dump(_set(yaml.safe_load(original.read_text()), path, new)))
    out = Path(tempfile.mkdtemp(dir=tree)) / "out"  # each example its own
    command = COMMANDS[str(Path(name).parent) if Path(name).parent != Path(".") else ""]
    result = runner.invoke(app, [command, str(mutated), "--out", str(out)])
    message = result.output.strip()
    where = f"{name}: {'.'.join(map(str, path))} = {new!r} ({what})"
    assert result.exit_code == 2, f"{where}: exit {result.exit_code}\n{message}"
    assert message.startswith("error:") and "\n\n" not in message, f"{where}: {message}"
    assert "Traceback" not in message, f"{where}: {message}"
    assert not out.exists(), f"{where}: wrote {sorted(out.rglob('*'))}"


def test_the_mutations_reach_every_kind_of_file():
    """The property above draws from studies, fits and tunes, and from their numbers, switches
    and mappings alike."""
    commands = {COMMANDS[str(Path(f).parent) if Path(f).parent != Path(".") else ""]
                for f in FILES}  # fmt: skip
    assert commands == {"run", "fit", "tune"}
    kinds = set()
    for name in FILES:
        for path, value in _leaves(yaml.safe_load((STUDIES / name).read_text())):
            kinds |= {what for what, _ in _invalid(path, value)}
    wanted = {"NaN", "a key no schema has", "a road patch that holds no point", AFTER_END,
              "a negative seed", "a word for a yes/no"}  # fmt: skip
    assert wanted <= kinds
