"""A study's stored runs: each run's time series and summary row, written atomically with
their digests, and read back only whole.

A run ``<run_id>`` is two files in the study's ``runs/`` folder: its time series
``<run_id>.parquet`` (where the simulation produced one) and then its row ``<run_id>.json``,
the summary row with the run's record, the time series' SHA-256 and the row's own digest. The
row lands last, so it is the run's 'done' mark. A row that does not parse or match its digest,
or whose time series is missing or does not match its digest (a folder copied half-way, a disk
that filled), is not a result: :func:`read_row` raises :class:`BrokenRunError`, and
:func:`set_aside` moves the run's files into ``runs/set_aside/`` so that it runs again. Rows
written before the digests (no ``sha256``) are read as they are, their time series checked to
be a whole Parquet file, and a spin-out they stored as ``failed`` read as ``spin-out``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from workbench.files import atomic_path, digest, file_sha256

SET_ASIDE = "set_aside"
TRACE_DIGEST = "time_series_sha256"  # the record's key for its time series' digest
ROW_DIGEST = "sha256"  # the stored row's key for the digest of all its other keys
WITH_TIME_SERIES = ("ok", "spin-out")  # statuses whose runs always have a time series


class BrokenRunError(Exception):
    """A stored run that does not read back whole; the message names the file and what is wrong."""


def _scalar(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not a summary value: {type(value).__name__}")


def write_time_series(runs_dir: Path, run_id: str, trace: pd.DataFrame) -> str:
    """Write ``runs_dir/<run_id>.parquet`` atomically; return its SHA-256 (hex)."""
    with atomic_path(runs_dir / f"{run_id}.parquet") as tmp:
        trace.to_parquet(tmp, index=False)
        return file_sha256(tmp)


def write_row(runs_dir: Path, run_id: str, row: dict[str, object], record: dict) -> None:
    """Write the run's row ``runs_dir/<run_id>.json`` (its 'done' mark) atomically, with its
    record and the digest of both."""
    content = json.loads(json.dumps(row | {"record": record}, default=_scalar))
    with atomic_path(runs_dir / f"{run_id}.json") as tmp:
        tmp.write_text(json.dumps(content | {ROW_DIGEST: digest(content)}) + "\n")


def _stored(runs_dir: Path, run_id: str) -> dict | None:
    """The stored row with its record, checked against its digest; None where there is none."""
    path = runs_dir / f"{run_id}.json"
    if not path.is_file():
        return None
    try:
        content = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BrokenRunError(f"{path}: its row does not parse ({exc}), cut short?") from None
    if not isinstance(content, dict) or content.get("run_id") != run_id:
        raise BrokenRunError(f"{path}: not the row of run {run_id}")
    if (
        ROW_DIGEST in content
        and digest({k: v for k, v in content.items() if k != ROW_DIGEST}) != (content[ROW_DIGEST])
    ):
        raise BrokenRunError(f"{path}: its content does not match its digest")
    for key in ("status", "reason"):
        if not isinstance(content.get(key), str):
            raise BrokenRunError(f"{path}: its row has no {key}")
    if content["status"] == "failed" and content["reason"].startswith("spin-out"):
        content["status"] = "spin-out"  # stored before a spin-out became an outcome of its own
    return content


def _check_time_series(runs_dir: Path, run_id: str, content: dict) -> None:
    path = runs_dir / f"{run_id}.parquet"
    expected = (content.get("record") or {}).get(TRACE_DIGEST)
    if expected is None and content["status"] not in WITH_TIME_SERIES:
        return  # a run that failed before its simulation ended, or a row from before digests
    if not path.is_file():
        raise BrokenRunError(f"{path}: missing, though its row {run_id}.json says the run ended")
    if expected is not None:
        if file_sha256(path) != expected:
            raise BrokenRunError(f"{path}: does not match the digest its row holds (cut short?)")
        return
    try:
        pq.read_metadata(path)
    except Exception as exc:  # pyarrow's errors for a file cut short: ArrowInvalid, OSError
        raise BrokenRunError(f"{path}: not a whole Parquet file ({exc})") from None


def read_row(runs_dir: Path, run_id: str) -> dict[str, object] | None:
    """The stored row of run ``run_id`` (without its record), None where it has none; raises
    :class:`BrokenRunError` where the row or its time series does not read back whole."""
    content = _stored(runs_dir, run_id)
    if content is None:
        return None
    _check_time_series(runs_dir, run_id, content)
    content.pop("record", None)
    content.pop(ROW_DIGEST, None)
    return content


def read_time_series(runs_dir: Path, run_id: str) -> pd.DataFrame:
    """The run's time series, checked against its row's digest (:class:`BrokenRunError`
    where it does not match)."""
    content = _stored(runs_dir, run_id)
    if content is None:
        raise BrokenRunError(f"{runs_dir / f'{run_id}.json'}: missing")
    _check_time_series(runs_dir, run_id, content)
    return pd.read_parquet(runs_dir / f"{run_id}.parquet")


def set_aside(runs_dir: Path, run_id: str) -> None:
    """Move run ``run_id``'s files into ``runs_dir/set_aside/`` (replacing an older pair)."""
    folder = runs_dir / SET_ASIDE
    folder.mkdir(exist_ok=True)
    for name in (f"{run_id}.json", f"{run_id}.parquet"):
        if (runs_dir / name).exists():
            os.replace(runs_dir / name, folder / name)
