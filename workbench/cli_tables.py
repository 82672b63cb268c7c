"""The command line's tables: what ``describe``, ``list``, ``run`` and ``fit`` print (rich)."""

from __future__ import annotations

from pathlib import Path
from types import UnionType
from typing import Annotated, Literal, Union, get_args, get_origin

import pandas as pd
from pydantic import BaseModel
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from workbench.studies.load import StudyError, load_study
from workbench.workflows.study import StudyResult


class UnknownFamilyError(ValueError):
    """``--tunings`` names no family; the message lists the known ones."""


def _format(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, dict):  # per-wheel values; the unit column names the wheels
        return "  ".join(f"{v:.1f}" for v in value.values())
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def print_describe(result, mu: float, params: Path | None) -> None:
    """``workbench describe``'s tables: each section's figures at ``mu``."""
    console = Console()
    source = str(params) if params else "default parameters (paper's car)"
    for section, figures in result.sections.items():
        table = Table(title=f"{section} — mu = {mu}, {source}", title_justify="left")
        table.add_column("quantity")
        table.add_column("value", justify="right")
        table.add_column("unit")
        table.add_column("note", overflow="fold")
        for f in figures:
            unit = f"{f.unit} ({' '.join(f.value)})" if isinstance(f.value, dict) else f.unit
            table.add_row(f.name, _format(f.value), unit, f.note)
        console.print(table)


def _type_name(annotation: object) -> str:
    """A tuning field's type as a reader writes it: ``tuple[float, ...]``, ``float | None``."""
    origin, args = get_origin(annotation), get_args(annotation)
    if origin is Annotated:
        return _type_name(args[0])
    if origin is Literal:
        return " | ".join(repr(a) for a in args)
    if origin in (Union, UnionType):
        return " | ".join(_type_name(a) for a in args)
    if origin is not None:
        inner = ", ".join("..." if a is Ellipsis else _type_name(a) for a in args)
        return f"{getattr(origin, '__name__', origin)}[{inner}]"
    return getattr(annotation, "__name__", str(annotation))


def _print_tunings(console: Console, family: str) -> None:
    """Every tuning field of ``family`` (or of the VSE: ``vse``) with its type, default and
    description, then the family's named tunings."""
    from controllers.registry import CONTROLLERS
    from controllers.vse import VSETuning

    if family != "vse" and family not in CONTROLLERS:
        known = ", ".join([*CONTROLLERS, "vse"])
        message = f"--tunings {family!r}: no such controller family; known: {known}."
        raise UnknownFamilyError(message)
    spec = CONTROLLERS.get(family)
    schema = spec.tuning if spec else VSETuning
    where = "a study's estimator" if spec is None else f"a study's {family} tunings"
    table = Table(title=f"{family} tuning fields ({where})", title_justify="left")
    for name in ("field", "type", "default", escape("meaning [unit]")):
        table.add_column(name, overflow="fold")
    for name, info in schema.model_fields.items():
        kind = _type_name(info.annotation)
        default = info.get_default(call_default_factory=True)
        shown = default.model_dump() if isinstance(default, BaseModel) else default
        table.add_row(
            escape(name), escape(kind), escape(repr(shown)), escape(info.description or "")
        )
    console.print(table)
    if spec is not None:
        console.print("named tunings ({preset: NAME} in a study): default (the defaults above)")
        for name, values in spec.presets.items():
            console.print(escape(f"  {name}: {values}"), highlight=False)
        _print_space(console, spec)


def _print_space(console: Console, spec) -> None:
    """The family's tuning space: what ``workbench tune`` searches, each knob's range and why."""
    if not spec.space:
        console.print(f"tuning space (workbench tune): none; {spec.name} has nothing to tune")
        return
    table = Table(title=f"{spec.name} tuning space (workbench tune)", title_justify="left")
    for name in ("knob", "bounds", "scale", "why (unit)"):
        table.add_column(name, overflow="fold")
    for knob in spec.space:
        lo, hi = knob.bounds
        scale = knob.scale + (", integer" if knob.integer else "")
        table.add_row(escape(knob.path), f"{lo:g} - {hi:g}", scale, escape(knob.why))
    console.print(table)


def print_known(studies: Path, tunings: str | None) -> None:
    """``workbench list``: the families and the studies in ``studies``, or one family's tuning
    fields (UnknownFamilyError for a family that does not exist)."""
    from controllers.registry import CONTROLLERS

    console = Console()
    if tunings is not None:
        _print_tunings(console, tunings)
        return
    table = Table(title="controllers", title_justify="left")
    for name in ("name", "tuning fields (defaults)", "named tunings", "what it does"):
        table.add_column(name, overflow="fold")
    for spec in CONTROLLERS.values():
        fields = ", ".join(f"{k}={v.default!r}" for k, v in spec.tuning.model_fields.items())
        table.add_row(spec.name, fields or "-", ", ".join(["default", *spec.presets]), spec.summary)
    console.print(table)
    table = Table(title=f"studies in {studies}/", title_justify="left")
    for name in ("file", "runs", "scenarios", "controllers / tunings"):
        table.add_column(name, overflow="fold")
    for path in sorted(studies.glob("*.yaml")):
        try:
            loaded = load_study(path)
        except StudyError as exc:
            table.add_row(path.name, "-", "invalid", str(exc))
            continue
        tunings = ", ".join(f"{c.name}: {'/'.join(c.tunings)}" for c in loaded.study.controllers)
        scenarios = ", ".join(s.name for s in loaded.study.scenarios)
        table.add_row(path.name, str(len(loaded.runs)), scenarios, tunings)
    console.print(table)


def print_study_result(result: StudyResult) -> None:
    """The study's runs, one line each (energy, efficiency, deviation), what was written, and
    each run that spun out or failed with its reason."""
    print_summary(result.summary)
    console, out_dir = Console(stderr=True), result.out_dir
    console.print(f"wrote {out_dir / 'summary.csv'}, {out_dir / 'runs'}/, {result.report}")
    for _, row in result.not_ok.iterrows():
        label = escape(f"{row.run_id} {row.scenario} {row.controller}/{row.tuning}: {row.reason}")
        mark = "[yellow]spin-out[/]" if row.status == "spin-out" else "[red]failed[/]"
        console.print(f"{mark} {label}", highlight=False)


def print_summary(summary: pd.DataFrame) -> None:
    """The study's runs, one line each: energy, efficiency, deviation."""
    table = Table(title="summary", title_justify="left")
    for name in (
        "scenario",
        "controller",
        "tuning",
        "status",
        "recup. kJ",
        "eff. %",
        "max dev. m",
    ):
        table.add_column(name)
    for _, row in summary.iterrows():
        table.add_row(
            row.scenario,
            row.controller,
            row.tuning,
            row.status,
            f"{row.recuperated_energy_J / 1e3:.1f}",
            f"{100 * row.regen_efficiency:.1f}",
            f"{row.max_deviation_m:.2f}",
        )
    Console(stderr=True).print(table)


def print_fitted(
    name: str, fitted: list[tuple[str, float, float, float]], objective: float, report: Path
) -> None:
    """The fit's parameters (study value, fitted value, local 1-sigma), its objective and its
    report."""
    table = Table(title=f"fit {name}", title_justify="left")
    for column in ("parameter", "study", "fitted", "1-sigma"):
        table.add_column(column)
    for parameter, default, value, sigma in fitted:
        table.add_row(parameter, f"{default:.4g}", f"{value:.4g}", f"{sigma:.3g}")
    Console().print(table)
    Console(stderr=True).print(f"objective {objective:.4g}; wrote {report}")
