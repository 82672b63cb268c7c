"""The bench's instruction table: each count's time on the ECU model is the count over the
model's clock and throughput (ecu.yaml), and the committed reference table holds to it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from workbench.deploy.bench_report import INSTRUCTION_COLUMNS, instruction_table

ROOT = Path(__file__).resolve().parents[1]
ECU = yaml.safe_load((ROOT / "workbench" / "deploy" / "ecu.yaml").read_text())


def _ms(instructions):
    cycles_per_s = float(ECU["clock_hz"]) * float(ECU["instructions_per_cycle"])  # "300.0e6": str
    return np.asarray(instructions) / cycles_per_s * 1e3


def test_the_table_times_each_counted_step_on_the_ecu_model_and_skips_the_uncounted():
    counted = {"mean": 3.0e6, "median": 2.9e6, "max": 6.0e6}
    figures = {
        "controllers": {"a": {"family": "nmpc", "instructions": counted},
                        "b": {"family": "sdre", "instructions": None}},
        "notes": {"a": "a note", "b": "not counted"},
    }  # fmt: skip
    table = instruction_table(figures)
    assert list(table.columns) == INSTRUCTION_COLUMNS and list(table.entry) == ["a"]
    np.testing.assert_allclose(table[["ecu_ms_mean", "ecu_ms_max"]].iloc[0], _ms([3e6, 6e6]))
    assert _ms(3e6) == 10.0  # 3 M instructions fill the 10 ms sample at 300 MHz, one a cycle


def test_the_reference_table_holds_to_the_ecu_model():
    table = pd.read_csv(ROOT / "results" / "reference" / "bench_instructions.csv")
    assert list(table.columns) == INSTRUCTION_COLUMNS
    assert (table.instructions_mean <= table.instructions_max).all()
    np.testing.assert_allclose(table.ecu_ms_mean, _ms(table.instructions_mean), atol=1e-4)
    np.testing.assert_allclose(table.ecu_ms_max, _ms(table.instructions_max), atol=1e-4)
