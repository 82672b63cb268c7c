"""The ``workbench`` command line. Errors in user input print one paragraph, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path
from types import UnionType
from typing import Annotated, Literal, NoReturn, Union, get_args, get_origin

import typer
from pydantic import BaseModel
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from models.parameters import ParameterError, load_params
from models.steady_state import SteadyStateError
from workbench.studies.executors import Executor
from workbench.studies.load import StudyError, load_study

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Workbench for regenerative-braking controllers of a front-motor electric car.",
)


@app.callback()
def main() -> None:
    """Compare braking controllers on the shared CasADi model of the paper's car."""


def _fail(message: str) -> NoReturn:
    Console(stderr=True, soft_wrap=True).print(
        f"[bold red]error:[/] {escape(message)}", highlight=False
    )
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
    from workbench.studies.describe import describe as compute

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


def _executor(executor: str, scheduler: str | None) -> Executor:
    """The --executor option, checked (and --scheduler only with dask)."""
    if executor not in get_args(Executor):
        _fail(
            f"--executor {executor!r}: allowed are {' and '.join(map(repr, get_args(Executor)))}."
        )
    if scheduler is not None and executor != "dask":
        _fail("--scheduler needs --executor dask.")
    return "dask" if executor == "dask" else "local"


DRY_RUN_OPTION = typer.Option("--dry-run", help="Print the run count and a wall-time estimate.")
JOBS_OPTION = typer.Option(min=1, max=64, help="Parallel worker processes.")
EXECUTOR_OPTION = typer.Option(help="local (process pool) or dask (a Dask cluster).")
SCHEDULER_OPTION = typer.Option(
    help="Dask scheduler address; default: a LocalCluster of --jobs workers."
)
BENCH_OPTION = typer.Option(
    help="A `workbench bench` bench.json: the report's at-a-glance table shows each family's "
    "C step time from it (kept with the results); default results/bench/bench.json where "
    "`workbench bench` has written one."
)
DEFAULT_BENCH = Path("results/bench/bench.json")  # where `workbench bench` writes by default
C_REPLAY_OPTION = typer.Option(
    "--c-replay/--no-c-replay",
    help="After the runs, build each deployable controller's C package (once per machine) and "
    "time its step on one of the study's own runs: the at-a-glance table's C column.",
)


@app.command()
def run(
    study: Annotated[Path, typer.Argument(help="Study YAML file.")],
    out: Annotated[
        Path | None, typer.Option(help="Output folder (default: the study's, results/<name>).")
    ] = None,
    jobs: Annotated[int, JOBS_OPTION] = 2,
    dry_run: Annotated[bool, DRY_RUN_OPTION] = False,
    executor: Annotated[str, EXECUTOR_OPTION] = "local",
    scheduler: Annotated[str | None, SCHEDULER_OPTION] = None,
    bench: Annotated[Path | None, BENCH_OPTION] = None,
    c_replay: Annotated[bool, C_REPLAY_OPTION] = True,
) -> None:
    """Run a study: summary.csv, runs/<run_id>.parquet and report.md with its plots. Runs that
    already have a result in the output folder are not run again."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from workbench.studies.estimate import estimated_wall_s, machine_costs, machine_folders
    from workbench.studies.executors import SchedulerError
    from workbench.studies.glance import write_c_times
    from workbench.studies.report import write_estimator, write_paper_values
    from workbench.studies.runner import pending, run_all, set_aside_broken

    bench = _bench_or_default(bench)
    c_times = _c_times(bench)
    mode = _executor(executor, scheduler)
    try:
        loaded = load_study(study)
    except (StudyError, ParameterError) as exc:
        _fail(str(exc))
    out_dir = out or loaded.output
    console = Console(stderr=True)
    todo = pending(loaded.runs, out_dir / "runs")
    measured = machine_costs(out_dir)
    estimate = estimated_wall_s([loaded.runs[i] for i in todo], jobs, measured)
    if c_replay:
        from workbench.deploy.replay import estimated_replay_s

        estimate += estimated_replay_s(loaded.runs, jobs, measured, machine_folders(out_dir))
    console.print(
        f"study [bold]{loaded.study.name}[/]: {len(loaded.runs)} runs -> {out_dir}; "
        f"{len(loaded.runs) - len(todo)} done already, {len(todo)} to run "
        f"(estimate {estimate:.0f} s with {jobs} job{'s' if jobs > 1 else ''})"
    )
    if dry_run:
        typer.echo(json.dumps({"runs": len(loaded.runs), "to_run": len(todo),
                               "estimated_wall_s": round(estimate, 1)}))  # fmt: skip
        return
    for line in set_aside_broken(loaded.runs, out_dir / "runs"):
        console.print(f"[yellow]set aside[/] {escape(line)}", highlight=False)
    columns = ("{task.description}", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=False) as progress:
        task = progress.add_task("running", total=len(loaded.runs))

        def done(row: dict) -> None:
            progress.advance(task)

        try:
            summary = run_all(loaded.runs, out_dir, jobs, done, mode, scheduler)
        except SchedulerError as exc:
            _fail(f"--scheduler {scheduler}: {exc}")
        except OSError as exc:  # the output folder: permissions, a full disk
            _fail(f"cannot write the results to {out_dir}: {exc}")
        if c_replay:
            _replay_c(loaded, summary, out_dir, jobs, progress)
    write_paper_values(loaded.study.paper_values, out_dir)
    write_estimator(loaded, out_dir)
    if bench is not None and c_times is not None:
        write_c_times(c_times, bench, out_dir)
    report = _report(out_dir)
    _print_summary(summary)
    console.print(f"wrote {out_dir / 'summary.csv'}, {out_dir / 'runs'}/, {report}")
    # a spin-out is what the car did under its controller, a result; a failed run is one that
    # could not be carried out (an error, a non-finite state): only that fails the command
    for _, row in summary[summary["status"] != "ok"].iterrows():
        label = escape(f"{row.run_id} {row.scenario} {row.controller}/{row.tuning}: {row.reason}")
        mark = "[yellow]spin-out[/]" if row.status == "spin-out" else "[red]failed[/]"
        console.print(f"{mark} {label}", highlight=False)
    if (summary["status"] == "failed").any():
        raise typer.Exit(code=1)


def _report(out_dir: Path) -> Path:
    """Render the study's report; a stored time series that does not match its row ends the
    command with one paragraph naming the file."""
    from workbench.studies.report import write_report
    from workbench.studies.store import BrokenRunError

    try:
        return write_report(out_dir)
    except BrokenRunError as exc:
        _fail(f"{exc}; `workbench run` on the study sets it aside and runs that run again.")


def _replay_c(loaded, summary, out_dir: Path, jobs: int, progress) -> None:
    """The C column: each deployable controller and tuning's C step on one of the study's
    runs (:mod:`workbench.deploy.replay`), with a progress line per phase."""
    from workbench.deploy.replay import replay_study, replayed_runs

    specs = replayed_runs(loaded.runs, set(summary.loc[summary["status"] == "ok", "run_id"]))
    if specs:
        tasks = {"recorded": progress.add_task("C packages, runs recorded", total=len(specs)),
                 "replayed": progress.add_task("C steps replayed", total=len(specs))}  # fmt: skip
        replay_study(specs, out_dir, jobs, lambda phase: progress.advance(tasks[phase]))


@app.command()
def fit(
    fit_file: Annotated[Path, typer.Argument(help="Fit YAML file.")],
    out: Annotated[
        Path | None, typer.Option(help="Output folder (default: the fit's, results/fits/<name>).")
    ] = None,
    jobs: Annotated[int, JOBS_OPTION] = 2,
    dry_run: Annotated[bool, DRY_RUN_OPTION] = False,
    executor: Annotated[str, EXECUTOR_OPTION] = "local",
    scheduler: Annotated[str | None, SCHEDULER_OPTION] = None,
) -> None:
    """Fit a study's unknown parameters to targets (CMA-ES): fit.md, fitted.yaml,
    fitted_params.yaml, evaluations.csv and convergence.png. Every candidate's runs are kept
    (content-addressed): a killed fit, run again, resumes."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from workbench.search.fit_file import FitError, load_fit
    from workbench.search.fit_report import write_fit
    from workbench.search.fitting import Evaluator, estimated_fit_s, planned_runs, run_fit
    from workbench.studies.estimate import machine_costs, measured_costs
    from workbench.studies.executors import SchedulerError

    mode = _executor(executor, scheduler)
    try:
        loaded = load_fit(fit_file)
    except FitError as exc:
        _fail(str(exc))
    out_dir = out or loaded.output
    runs = planned_runs(loaded)
    own = measured_costs([out_dir / "evaluations"])  # this fit's new cars, where it ran before
    estimate = estimated_fit_s(loaded, jobs, machine_costs(out_dir), own)
    console = Console(stderr=True)
    console.print(
        f"fit [bold]{loaded.fit.name}[/]: {len(loaded.names)} parameters, {len(loaded.rows)} "
        f"target rows, at most {runs} runs -> {out_dir} (estimate {estimate:.0f} s with {jobs} "
        f"job{'s' if jobs > 1 else ''}; runs done already are not run again)"
    )
    if dry_run:
        plan = {"parameters": loaded.names, "rows": len(loaded.rows), "max_runs": runs}
        typer.echo(json.dumps(plan | {"estimated_wall_s": round(estimate, 1)}))
        return
    columns = ("{task.description}", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=False) as progress:
        task = progress.add_task("fitting", total=runs)
        evaluate = Evaluator(
            loaded, out_dir, jobs, mode, scheduler, lambda _: progress.advance(task)
        )
        try:
            result = run_fit(loaded, evaluate)
        except SchedulerError as exc:
            _fail(f"--scheduler {scheduler}: {exc}")
        except OSError as exc:
            _fail(f"cannot write the fit to {out_dir}: {exc}")
        progress.update(task, completed=runs)
    report = write_fit(loaded, result, out_dir)
    assert result.best is not None and result.sensitivity_best is not None
    table = Table(title=f"fit {loaded.fit.name}", title_justify="left")
    for name in ("parameter", "study", "fitted", "1-sigma"):
        table.add_column(name)
    defaults = loaded.default_values()
    for name in loaded.names:
        table.add_row(name, f"{defaults[name]:.4g}", f"{result.best.values[name]:.4g}",
                      f"{result.sensitivity_best.sigma[name]:.3g}")  # fmt: skip
    Console().print(table)
    console.print(f"objective {result.best.objective:.4g}; wrote {report}")


@app.command()
def tune(
    tune_file: Annotated[Path, typer.Argument(help="Tune YAML file.")],
    out: Annotated[
        Path | None, typer.Option(help="Output folder (default: the tune's, results/tune/<name>).")
    ] = None,
    jobs: Annotated[int, JOBS_OPTION] = 2,
    dry_run: Annotated[bool, DRY_RUN_OPTION] = False,
    executor: Annotated[str, EXECUTOR_OPTION] = "local",
    scheduler: Annotated[str | None, SCHEDULER_OPTION] = None,
    bench: Annotated[Path | None, BENCH_OPTION] = None,
) -> None:
    """Tune every family at each deviation budget (CMA-ES, equal evaluations), beside the
    clairvoyant frontier; the tuned tunings run on the held-out studies: tuned.csv,
    frontier.csv, tuned_tunings.yaml, held_out.csv, report.md. Resumable."""
    import time

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from workbench.search.candidates import BatchRunner
    from workbench.search.frontier import frontier
    from workbench.search.held_out import held_out_frame, held_out_studies
    from workbench.search.tune import (
        estimated_search_s,
        evaluations_per_family,
        planned_runs,
        run_tune,
        tuned_name,
        tuned_tunings,
    )
    from workbench.search.tune_file import TuneError, load_tune
    from workbench.search.tune_report import write_tune
    from workbench.studies.estimate import machine_costs, run_s
    from workbench.studies.executors import SchedulerError

    mode = _executor(executor, scheduler)
    c_times = _c_times(_bench_or_default(bench))
    try:
        loaded = load_tune(tune_file)
    except TuneError as exc:
        _fail(str(exc))
    out_dir = out or loaded.output
    runs = planned_runs(loaded)
    solve_s = 20.0  # one frontier problem, ipopt (~15-20 s for a 6 s braking phase, measured)
    frontier_s = solve_s * len(loaded.scenarios) * len(loaded.tune.budgets)
    measured = machine_costs(out_dir)
    estimate = estimated_search_s(
        loaded, jobs, lambda specs: sum(run_s(s, measured) for s in specs)
    )
    estimate += frontier_s
    console = Console(stderr=True)
    evaluations = evaluations_per_family(loaded)
    console.print(
        f"tune [bold]{loaded.tune.name}[/]: {len(loaded.tune.families)} families x "
        f"{evaluations} evaluations x {len(loaded.scenarios)} scenarios, at most {runs} runs, "
        f"{len(loaded.tune.held_out)} held-out studies -> {out_dir} (search and frontier: "
        f"estimate {estimate:.0f} s with {jobs} job{'s' if jobs > 1 else ''}; held-out runs "
        "after; runs done already are not run again)"
    )
    if dry_run:
        plan = {"families": {f: list(k) for f, k in loaded.knobs.items()},
                "evaluations_per_family": evaluations, "max_runs": runs,
                "frontier_problems": len(loaded.scenarios) * len(loaded.tune.budgets),
                "estimated_wall_s": round(estimate, 1)}  # fmt: skip
        typer.echo(json.dumps(plan))
        return
    started = time.perf_counter()
    columns = ("{task.description}", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    try:
        with Progress(*columns, console=console, transient=False) as progress:
            task = progress.add_task("tuning", total=runs)
            batch = BatchRunner(out_dir / "evaluations", jobs, mode, scheduler,
                                lambda _: progress.advance(task))  # fmt: skip
            result = run_tune(loaded, batch)
            progress.update(task, completed=runs)
        console.print("frontier: the clairvoyant bound at every scenario and budget")
        edge = frontier(loaded, out_dir / "evaluations" / "runs", out_dir / "frontier")
        tunings = tuned_tunings(loaded, result)
        budgets = {tuned_name(b): b for b in loaded.tune.budgets}
        held = []
        for study in held_out_studies(loaded, tunings, out_dir / "held_out"):
            console.print(f"held out: {study.study.name}, {len(study.runs)} runs")
            summary = BatchRunner(out_dir / "held_out" / study.path.stem, jobs, mode,
                                  scheduler)([study.runs])[0]  # fmt: skip
            held.append(held_out_frame(summary, study.path.stem, budgets))
    except SchedulerError as exc:
        _fail(f"--scheduler {scheduler}: {exc}")
    except OSError as exc:
        _fail(f"cannot write the tune to {out_dir}: {exc}")
    import pandas as pd

    from workbench.search.held_out import HELD_OUT_COLUMNS

    held_frame = pd.concat(held) if held else pd.DataFrame(columns=HELD_OUT_COLUMNS)
    wall = time.perf_counter() - started
    report = write_tune(loaded, result, edge, held_frame, out_dir, c_times, wall)
    console.print(f"wrote {report} ({wall:.0f} s; dry-run estimate {estimate:.0f} s)")


def _print_summary(summary) -> None:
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


@app.command()
def codegen(
    target: Annotated[str, typer.Argument(help="Controller (sdre, ...), vse or plant.")],
    out: Annotated[Path, typer.Option(help="Folder of the C package.")],
    tuning: Annotated[
        str, typer.Option(help="Named tuning (`workbench list` shows them).")
    ] = "default",
    params: Annotated[
        Path | None,
        typer.Option(
            help="YAML file overriding parameters (sections vehicle, tyre, motor, battery)."
        ),
    ] = None,
    fmu: Annotated[
        bool,
        typer.Option(
            "--fmu", help="Also build an FMI 2.0 co-simulation FMU of the step (docs/fmi.md)."
        ),
    ] = False,
) -> None:
    """Generate a self-contained C package of a controller's step (or the plant's), with a
    harness that replays a trace recorded from Python. Build with `make -C OUT`, check with
    `make -C OUT check`. With --fmu, also OUT/regen_TARGET.fmu."""
    from models.build import build_model
    from workbench.deploy.fmu import FmuError, write_fmu
    from workbench.deploy.targets import DeployError, generate
    from workbench.sim.simulator import SimulationSettings

    console = Console(stderr=True)
    settings = SimulationSettings()
    try:
        car = build_model(load_params(params))
        result = generate(car, target, tuning, out, settings)
        name = f"regen_{result.deployment.name}"
        fmu_path = out / f"{name}.fmu"
        if fmu and (result.written or not fmu_path.is_file()):
            write_fmu(result.deployment, out, settings.sample_time)
    except ParameterError as exc:
        _fail(str(exc))
    except (DeployError, FmuError) as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(f"cannot write the package to {out}: {exc.strerror or exc}.")
    state = (
        f"written ({result.steps} samples recorded for the harness)"
        if result.written
        else "up to date (same fingerprint): nothing written"
    )
    console.print(f"{out}: {name} package {state}", highlight=False)
    console.print(f"build: make -C {out}    check: make -C {out} check", highlight=False)
    if fmu:
        console.print(f"FMU: {fmu_path} (FMI 2.0 co-simulation, linux64)", highlight=False)


@app.command()
def bench(
    out: Annotated[Path, typer.Option(help="Folder of bench.md / bench.json.")] = Path(
        "results/bench"
    ),
    as_json: Annotated[bool, typer.Option("--json", help="Print the figures as JSON.")] = False,
    repeats: Annotated[
        int, typer.Option(min=1, help="Replays of each C trace (per sample the fastest counts).")
    ] = 20,
    instructions: Annotated[
        bool,
        typer.Option(
            "--instructions/--no-instructions",
            help="Count each C step's instructions with valgrind's callgrind (where installed).",
        ),
    ] = True,
    studies: Annotated[
        bool,
        typer.Option(
            "--studies/--no-studies",
            help="Time the simulation and the paper, compare and sweep studies (minutes).",
        ),
    ] = True,
) -> None:
    """Per-step cost of every controller, Python vs generated C (µs and instructions), the
    simulation's real-time factor and the studies' wall times (about ten minutes); writes
    OUT/bench.md."""
    from models.build import build_model
    from workbench.deploy.bench import run_bench, write
    from workbench.studies.worker import native_stdout_silenced

    console = Console(stderr=True)
    root = Path(__file__).resolve().parents[1]
    with native_stdout_silenced():
        figures = run_bench(
            build_model(), root, out, lambda n: console.print(f"bench: {n}"), repeats,
            instructions, studies,
        )  # fmt: skip
    path = write(figures, out)
    if as_json:
        keep = ("controllers", "sim_realtime_factor", "paper_study_wall_s",
                "compare_study_wall_s", "sweep_1_worker_s", "sweep_2_workers_s")  # fmt: skip
        typer.echo(json.dumps({k: figures[k] for k in keep}, indent=2))
    else:
        console.print(f"wrote {path}")


@app.command()
def report(
    folder: Annotated[Path, typer.Argument(help="A study's output folder.")],
    bench: Annotated[Path | None, BENCH_OPTION] = None,
) -> None:
    """Re-render report.md and its plots from a study's saved results."""
    from workbench.studies.glance import write_c_times

    if not (folder / "summary.csv").is_file():
        _fail(f"{folder}: no summary.csv here; give the output folder of a study run.")
    c_times = _c_times(bench)
    if bench is not None and c_times is not None:
        write_c_times(c_times, bench, folder)
    typer.echo(str(_report(folder)))


def _bench_or_default(bench: Path | None) -> Path | None:
    """``--bench FILE``, else :data:`DEFAULT_BENCH` where `workbench bench` has written it."""
    return bench if bench is not None or not DEFAULT_BENCH.is_file() else DEFAULT_BENCH


def _c_times(bench: Path | None) -> dict[str, dict] | None:
    """The C step times of ``--bench FILE`` (None without one); a bad file ends the command."""
    from workbench.studies.glance import read_c_times

    if bench is None:
        return None
    try:
        return read_c_times(bench)
    except ValueError as exc:
        _fail(str(exc))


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
        _fail(f"--tunings {family!r}: no such controller family; known: {known}.")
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


@app.command(name="list")
def list_known(
    studies: Annotated[Path, typer.Option(help="Folder of study files.")] = Path("studies"),
    tunings: Annotated[
        str | None,
        typer.Option(help="A family (or vse): its tuning fields, units and named tunings."),
    ] = None,
) -> None:
    """The studies, controllers and tunings the workbench knows."""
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
