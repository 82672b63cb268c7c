"""The front page and the docs: the README's Quick start is exactly two commands and CI runs its
test command verbatim; its result table is the reference tables' numbers; the docs' examples
are valid and their module map names every module; no run of 40 words stands in two Markdown
files."""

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

    text = (ROOT / "docs" / "scenarios.md").read_text()
    section = text.split("## The road", 1)[1].split("\n## ", 1)[0]
    block = re.findall(r"```yaml\n(.*?)```", section, flags=re.S)[0]
    scenarios = [Scenario.model_validate(s) for s in yaml.safe_load(block)["scenarios"]]
    assert [len(s.road.patches) for s in scenarios] == [1, 1]


def _yaml_blocks(heading: str) -> list[str]:
    text = (ROOT / "docs" / "scenarios.md").read_text()
    section = text.split(heading, 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```yaml\n(.*?)```", section, flags=re.S)


def test_the_readme_driver_and_manoeuvre_examples_are_valid_scenarios():
    import yaml

    from workbench.sim.scenarios import Scenario

    drivers = yaml.safe_load(_yaml_blocks("## A driver who steers")[0])["scenarios"]
    assert [Scenario.model_validate(s).driver.path.kind for s in drivers] == ["lane", "circle"]
    manoeuvres = yaml.safe_load(_yaml_blocks("## Standard manoeuvres")[0])["scenarios"]
    kinds = [Scenario.model_validate(s).manoeuvre.kind for s in manoeuvres]
    assert kinds == ["iso7975", "sine_with_dwell", "sine_with_dwell", "split_mu", "friction_drop"]


def test_the_module_tables_name_every_module_and_only_modules_that_exist():
    text = (ROOT / "docs" / "architecture.md").read_text()
    named = set(re.findall(r"`((?:models|controllers|workbench)/[a-z_/]+\.py)`", text))
    modules = {
        str(path.relative_to(ROOT))
        for package in ("models", "controllers", "workbench")
        for path in (ROOT / package).rglob("*.py")
        if path.name != "__init__.py"
    }
    assert sorted(modules - named) == [], "modules docs/architecture.md does not name"
    assert sorted(named - modules) == [], "modules docs/architecture.md names that do not exist"


# the README's result table: (controller, tuning) of the compare study, its label, and the
# bench entry that counts its package's C step (None: not counted by the bench)
RESULT_ROWS = [
    ("friction_only", "default", "friction only", None),
    ("phased_regen", "default", "motor first, then friction", None),
    ("sdre", "Q1", "SDRE, Q1", None),
    ("sdre", "Q2", "SDRE, Q2", "sdre"),
    ("two_stage", "energy_osqp", "two-stage LQR + QP, energy", None),
    ("two_stage", "stability_osqp", "two-stage LQR + QP, stability", "two_stage"),
    ("nmpc", "energy_rti", "NMPC, energy_rti", "nmpc_rti"),
    ("nmpc", "stability_rti", "NMPC, stability_rti", None),
]
TABLE_START = "<!-- result table: tests/test_readme.py checks it against the reference tables -->"
TABLE_END = "<!-- end of the result table -->"


def _count(n: float) -> str:
    return f"{n / 1e3:.0f} k" if n < 1e6 else f"{n / 1e6:.1f} M"


def result_table() -> str:
    """The README's result table, from the reference tables alone."""
    import pandas as pd

    runs = pd.read_csv(ROOT / "results" / "reference" / "compare_summary.csv")
    steps = pd.read_csv(ROOT / "results" / "reference" / "bench_instructions.csv")
    steps = steps.set_index("entry")
    scenarios = list(dict.fromkeys(runs.scenario))
    header = ["controller"] + [
        f"scenario {i + 1}, {runs[runs.scenario == s].decel_cmd.iloc[0]:g} m/s²"
        for i, s in enumerate(scenarios)
    ]
    lines = ["| " + " | ".join([*header, "C step: instructions mean / max (TC3xx ms)"]) + " |",
             "| " + " | ".join(["---"] * (len(header) + 1)) + " |"]  # fmt: skip
    for controller, tuning, label, entry in RESULT_ROWS:
        cells = [label]
        for scenario in scenarios:
            (row,) = runs[(runs.scenario == scenario) & (runs.controller == controller)
                          & (runs.tuning == tuning)].itertuples()  # fmt: skip
            cells.append(f"{row.recuperated_energy_J / 1e3:.1f} kJ · {row.max_deviation_m:.2f} m")
        if entry is None:
            cells.append("–")
        else:
            c = steps.loc[entry]
            cells.append(f"{_count(c.instructions_mean)} / {_count(c.instructions_max)} "
                         f"({c.ecu_ms_mean:.2f} / {c.ecu_ms_max:.2f})")  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def test_the_readme_result_table_is_the_reference_tables_numbers():
    text = (ROOT / "README.md").read_text()
    table = text.split(TABLE_START, 1)[1].split(TABLE_END, 1)[0].strip()
    assert table == result_table(), "the README's table, as the reference tables give it:\n" + (
        result_table()
    )


def test_the_readme_is_a_front_page_whose_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target


def _markdown_files() -> list[Path]:
    import subprocess

    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "*.md"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout.split()  # fmt: skip
    return [ROOT / name for name in listed if (ROOT / name).is_file()]


RUN = 40  # words: a run this long standing in two files is a copied paragraph


def test_no_run_of_40_words_stands_in_two_markdown_files():
    where: dict[str, set[str]] = {}
    for path in _markdown_files():
        words = re.findall(r"\w+", path.read_text().lower())
        for i in range(len(words) - RUN + 1):
            where.setdefault(" ".join(words[i : i + RUN]), set()).add(str(path.relative_to(ROOT)))
    shared = {tuple(sorted(files)) for files in where.values() if len(files) > 1}
    assert not shared, f"files sharing a run of {RUN} words: {sorted(shared)}"
