"""The commands as a user types them: ``workbench codegen``'s refusals (one line, exit 2,
nothing written), ``codegen --fmu``, ``run --dry-run`` and ``bench``."""

from __future__ import annotations

import ctypes
import json
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from workbench.cli import app
from workbench.studies.load import load_study

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["nosuch"], "no code generation for 'nosuch'; targets: sdre, two_stage, nmpc"),
        (["friction_only"], "no code generation for 'friction_only'"),  # a family without C
        (["vse", "--tuning", "Q2"], "vse has one tuning, 'default'"),  # none applies
        (["sdre", "--tuning", "nosuch"], "has no tuning 'nosuch'; known: default, Q1, Q2"),
        (["nmpc", "--tuning", "default"], "code generation is for the real-time iteration"),
    ],
)
def test_codegen_refuses_in_one_line_and_writes_nothing(tmp_path, args, says):
    out = tmp_path / "package"
    result = runner.invoke(app, ["codegen", *args, "--out", str(out)])
    assert result.exit_code == 2
    assert says in result.output
    assert len(result.output.strip().splitlines()) == 1 and "Traceback" not in result.output
    assert not out.exists()


def test_run_dry_run_prints_the_plan_and_writes_nothing(tmp_path):
    study = ROOT / "studies" / "smoke.yaml"
    out = tmp_path / "results"
    result = runner.invoke(app, ["run", str(study), "--out", str(out), "--dry-run"])
    assert result.exit_code == 0, result.output
    plan = json.loads(next(ln for ln in result.output.splitlines() if ln.startswith("{")))
    runs = len(load_study(study).runs)
    assert plan["runs"] == plan["to_run"] == runs > 0
    assert plan["estimated_wall_s"] > 0
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_codegen_fmu_writes_an_fmi2_archive_whose_binary_loads(tmp_path):
    out = tmp_path / "brake_ecu"
    result = runner.invoke(app, ["codegen", "brake_ecu", "--out", str(out), "--fmu"])
    assert result.exit_code == 0, result.output
    fmu = out / "regen_brake_ecu.fmu"
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
        description = ET.fromstring(archive.read("modelDescription.xml"))
        archive.extract("binaries/linux64/regen_brake_ecu.so", tmp_path / "unzipped")
    assert {"modelDescription.xml", "binaries/linux64/regen_brake_ecu.so"} <= names
    assert description.get("fmiVersion") == "2.0"
    assert description.find("CoSimulation").get("modelIdentifier") == "regen_brake_ecu"
    library = ctypes.CDLL(str(tmp_path / "unzipped" / "binaries/linux64/regen_brake_ecu.so"))
    library.fmi2GetVersion.restype = ctypes.c_char_p
    assert library.fmi2GetVersion() == b"2.0"


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_bench_measures_each_entry_and_writes_its_files(tmp_path, monkeypatch):
    """``workbench bench`` on two of the SDRE's entries (the bench's own list is minutes): the
    generated one replayed in C and counted, the Python-only one timed; the files agree with
    the printed figures, each count's ECU time is the count at the ECU model's clock."""
    import math

    import pandas as pd

    from workbench.deploy import bench

    kept = tuple(e for e in bench.entries() if e.name in ("sdre", "sdre_scipy_care"))
    monkeypatch.setattr(bench, "entries", lambda: kept)
    out = tmp_path / "bench"
    args = ["bench", "--out", str(out), "--repeats", "2", "--no-studies", "--json"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    printed = json.loads(result.output[result.output.index("{") :])
    stored = json.loads((out / "bench.json").read_text())
    assert printed["controllers"] == stored["controllers"] and stored["repeats"] == 2
    assert set(stored["controllers"]) == {"sdre", "sdre_scipy_care"}
    assert math.isnan(printed["sim_realtime_factor"])  # --no-studies: not measured
    c = stored["controllers"]["sdre"]
    assert c["c_max_rel_error"] <= 1e-6  # the C step replays the Python step's trace
    counted = c["instructions"]
    assert 0 < counted["median"] <= counted["max"] and counted["mean"] <= counted["max"]
    python = stored["controllers"]["sdre_scipy_care"]
    assert python["c_us"] is None
    assert python["python_us"]["median"] <= python["python_us"]["p99"] <= python["python_us"]["max"]
    table = pd.read_csv(out / "instructions.csv")
    assert list(table.entry) == ["sdre"]  # the Python-only entry has nothing to count
    row = table.iloc[0]
    assert row.instructions_max == pytest.approx(counted["max"], rel=1e-4)
    ecu = yaml.safe_load((ROOT / "workbench" / "deploy" / "ecu.yaml").read_text())
    per_s = float(ecu["clock_hz"]) * float(ecu["instructions_per_cycle"])
    assert row.ecu_ms_max == pytest.approx(counted["max"] / per_s * 1e3, rel=1e-3)
    report = (out / "bench.md").read_text()
    assert "sdre_scipy_care" in report and "sdre" in report
