"""The ``workbench`` command line. Errors in user input print one paragraph, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from models.parameters import ParameterError, load_params
from models.steady_state import SteadyStateError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Workbench for regenerative-braking controllers of a front-motor electric car.",
)


@app.callback()
def main() -> None:
    """Compare braking controllers on the shared CasADi model of the paper's car."""


def _fail(message: str) -> None:
    Console(stderr=True).print(f"[bold red]error:[/] {message}", highlight=False)
    raise typer.Exit(code=2)


def _format(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, dict):  # per-wheel values; the unit column names the wheels
        return "  ".join(f"{v:.1f}" for v in value.values())
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


@app.command()
def describe(
    mu: Annotated[float, typer.Option(min=0.05, max=1.5, help="Road friction coefficient.")] = 0.3,
    params: Annotated[
        Path | None,
        typer.Option(
            help="YAML file overriding parameters (sections vehicle, tyre, motor, battery)."
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """Static loads, cornering stiffness, understeer, yaw gain, regen limits, axle capacities."""
    from models.build import build_model
    from workbench.describe import describe as compute

    try:
        car = build_model(load_params(params))
        result = compute(car, mu)
    except ParameterError as exc:
        _fail(str(exc))
    except SteadyStateError as exc:
        _fail(f"{exc}. Try a higher --mu or check the tyre parameters.")
    if as_json:
        typer.echo(json.dumps(result.as_dict(), indent=2))
        return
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
