"""Results carry provenance: each run's record holds what it ran (the car's content and digest,
the tuning, the versions, the seed, the information condition), and the evidence the report
shows is a run metric computed on the run's own car, not the default one."""

from __future__ import annotations

import textwrap

import numpy as np
import pandas as pd

from models.parameters import load_params
from models.tyre import MagicFormulaTyre
from workbench.files import digest
from workbench.studies.load import load_study
from workbench.studies.record import stored_record
from workbench.studies.runner import run_all

STUDY = """\
name: provenance
params: {params}
scenarios:
  - name: s3_short
    speed_kmh: 100
    mu: 0.3
    steering: {{t_start: 0.2, ramp_s: 0.5, lateral_accel_fraction: 0.6}}
    braking: {{t_start: 1.0, ramp_s: 0.3, decel: 1.72}}
    duration: 3.0
controllers:
  - name: friction_only
"""
# a car 40 % heavier whose tyre saturates earlier in combined slip (stiffer cosine weighting)
HEAVY = """\
vehicle: {m: 2431.8}
tyre: {combined: {rBx1: 20.0}}
"""


def _run(tmp_path, name, params):
    path = tmp_path / f"study_{name}.yaml"
    path.write_text(textwrap.dedent(STUDY.format(params=params)))
    loaded = load_study(path)
    summary = run_all(loaded.runs, tmp_path / name, jobs=1)
    return loaded.runs[0], summary.iloc[0], tmp_path / name / "runs"


def test_the_record_holds_the_resolved_car_not_just_its_file(tmp_path):
    (tmp_path / "heavy.yaml").write_text(HEAVY)
    spec, row, runs = _run(tmp_path, "heavy", "heavy.yaml")
    assert row.status == "ok"
    record = stored_record(spec.run_id, runs)
    params = record["params"]
    assert params["content"]["vehicle"]["m"] == 2431.8
    assert params["content"]["tyre"]["combined"]["rBx1"] == 20.0
    resolved = digest(load_params(tmp_path / "heavy.yaml").model_dump())
    assert params["sha256"] == spec.params_sha256 == resolved
    assert params["label"] == "heavy.yaml"  # a label: no path of this machine
    assert row.params == "heavy.yaml" and spec.params_sha256.startswith(row.params_sha256)
    assert record["tuning"] == spec.tuning and record["seed"] == spec.seed
    assert record["information"]["name"] == "truth" and record["information"]["state"] == "truth"
    assert {"python", "casadi", "numpy", "regen-workbench"} <= set(record["versions"])
    # editing the file afterwards changes neither the stored record nor (resumed) the row
    (tmp_path / "heavy.yaml").write_text("vehicle: {m: 1000.0}\n")
    assert stored_record(spec.run_id, runs)["params"]["content"]["vehicle"]["m"] == 2431.8


def test_evidence_is_computed_on_each_runs_own_car(tmp_path):
    (tmp_path / "heavy.yaml").write_text(HEAVY)
    _, heavy, runs = _run(tmp_path, "heavy", "heavy.yaml")
    _, default, _ = _run(tmp_path, "default", "null")
    # the brakes cannot take more than the kinetic energy the car loses (tyre slip and rolling
    # resistance take the rest): with the default car's mass the heavy car's share would be
    # about 1.4 times its true value, above 1
    for row in (heavy, default):
        assert 0.5 < row.braking_share_of_ke <= 1.0, row.braking_share_of_ke
    trace = pd.read_parquet(runs / f"{heavy.run_id}.parquet")
    phase = trace[trace.decel_cmd > 0]
    speed2 = trace.u_f**2 + trace.v**2
    drop = 0.5 * 2431.8 * (speed2.loc[phase.index[0]] - speed2.iloc[-1])
    np.testing.assert_allclose(heavy.braking_share_of_ke, heavy.braking_energy_J / drop)
    # the envelope is the heavy car's own tyre, which differs from the default one
    alpha = np.radians(heavy.front_slip_angle_deg)
    own = MagicFormulaTyre(load_params(tmp_path / "heavy.yaml").tyre).combined_envelope(alpha, 0.3)
    other = MagicFormulaTyre(load_params().tyre).combined_envelope(alpha, 0.3)
    np.testing.assert_allclose(heavy.front_envelope, own)
    assert abs(own - other) > 0.01, (own, other)
    assert 0.0 <= heavy.motor_share <= 1.0 and default.motor_share == 0.0  # friction only


def test_the_record_holds_the_ecu_model_a_condition_names(tmp_path):
    (tmp_path / "heavy.yaml").write_text(HEAVY)
    path = tmp_path / "study_ecu.yaml"
    text = (
        STUDY.format(params="null") + "information:\n  heavier: {controller_params: heavy.yaml}\n"
    )
    path.write_text(textwrap.dedent(text))
    loaded = load_study(path)
    summary = run_all(loaded.runs, tmp_path / "ecu", jobs=1)
    assert (summary["status"] == "ok").all()
    record = stored_record(loaded.runs[0].run_id, tmp_path / "ecu" / "runs")
    assert record["information"]["name"] == "heavier"
    assert record["params"]["content"]["vehicle"]["m"] == 1737.0  # the plant: the default car
    assert record["controller_params"]["content"]["vehicle"]["m"] == 2431.8  # the ECU's model
    assert record["controller_params"]["sha256"] == loaded.runs[0].controller_params_sha256
