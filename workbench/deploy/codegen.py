"""Self-contained C packages of a controller's step (or the plant's), verified by replay.

``write_package`` turns a :class:`controllers.deployment.Deployment` and a trace recorded from
the Python controller into a folder that needs a C99 compiler and libm (and, where the
deployment names them, the installed casadi's solver libraries: ``Deployment.libraries``):

- ``<function>.c/.h``: CasADi's generated code of the step;
- ``regen_<name>.h/.c``: the documented step ``regen_<name>_step(in, out, work)`` on plain
  structs (every size fixed at generation: no malloc), and ``regen_<name>_reset(in)`` which
  sets the memory arguments to their values at the start of the recorded trace;
- ``harness.c`` and ``trace.bin``: replays the recorded arguments, compares every result with
  the Python controller's and prints one JSON line (errors, µs per step); exits 1 when a
  result is off by more than the deployment's tolerance;
- ``Makefile`` (``make``, ``make check``; ``make float``, ``make check-float``: the same step
  in single precision, ``casadi_real`` float, with DAQP built from its source in ``daqp/``
  where the step solves with it), ``CMakeLists.txt`` (``ctest``, double), ``README.md``,
  ``manifest.json`` (the fingerprint of the configuration: regenerating an unchanged
  controller writes nothing).

Generation, build and run are separate steps: ``workbench codegen`` writes, ``make -C DIR``
builds, ``make -C DIR check`` runs.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from controllers.deployment import Deployment, flat
from models.compiled import casadi_dir
from models.generated_c import patched
from workbench.deploy.build_files import (
    cmake_links,
    float_build,
    make_links,
    template,
)
from workbench.files import atomic_path, digest, file_sha256

FORMAT_VERSION = 4  # bump when the package layout changes: every fingerprint changes with it
DOUBLE, FLOAT = "double", "float"  # a package's two builds, by its casadi_real
# CasADi's generated entry points take work arrays (iw, w, mem) that a given Function may not
# use; the pragma keeps -Wextra -Werror on everything else
GENERATED_PRAGMA = '#pragma GCC diagnostic ignored "-Wunused-parameter"\n'


@dataclass(frozen=True)
class Trace:
    """Arguments and results of the step at every recorded sample, each row one flat vector."""

    args: np.ndarray  # (steps, total argument size)
    results: np.ndarray  # (steps, total result size)
    step_us: np.ndarray | None = None  # wall time of each recorded Python step [µs]
    iterations: np.ndarray | None = None  # the solver iterations of each recorded step


def record(stepper, run) -> Trace:
    """Run ``run(recorder)`` and keep every (arguments, results) of the step Function the
    ``stepper`` (a controller, or the VSE) reports in ``last_call`` after each ``step`` (steps
    it made otherwise are skipped). The recorder stands in for the stepper: it passes every
    other attribute through."""
    args, results, step_us, iterations = [], [], [], []

    class Recorder:
        def __getattr__(self, name):
            return getattr(stepper, name)

        def step(self, *step_args, **kwargs):
            start = time.perf_counter_ns()
            out = stepper.step(*step_args, **kwargs)
            elapsed = time.perf_counter_ns() - start
            if stepper.last_call is not None:
                a, r = stepper.last_call
                args.append(flat(a))
                results.append(flat(r))
                step_us.append(elapsed / 1e3)
                iterations.append(getattr(out, "iterations", 0))
            return out

    run(Recorder())
    if not args:
        raise ValueError("the run recorded no step of the deployed Function")
    return Trace(np.vstack(args), np.vstack(results), np.array(step_us), np.array(iterations))


def record_intervals(run) -> Trace:
    """Run ``run(observer)`` and keep the (arguments, results) the observer is shown."""
    args, results = [], []

    def observer(a: list, r: list) -> None:
        args.append(flat(a))
        results.append(flat(r))

    run(observer)
    return Trace(np.vstack(args), np.vstack(results))


def fingerprint(config: dict) -> str:
    """Hash of everything the package depends on (configuration, parameters, versions)."""
    return digest(dict(config, format=FORMAT_VERSION, casadi=ca.CasadiMeta.version()))


def _sizes(f: ca.Function, side: str) -> list[int]:
    n = f.n_in() if side == "in" else f.n_out()
    numel = f.numel_in if side == "in" else f.numel_out
    return [int(numel(i)) for i in range(n)]


def _struct(name: str, ports, sizes: list[int], const: str = "") -> str:
    lines = [f"typedef struct {{{const}"]
    for port, size in zip(ports, sizes, strict=True):
        field = port.name if size == 1 else f"{port.name}[{size}]"
        lines.append(f"    casadi_real {field}; /* [{port.unit}] {port.doc} */")
    lines.append(f"}} {name};")
    return "\n".join(lines)


def _header(d: Deployment, fn: str) -> str:
    f = d.function
    p = f"regen_{d.name}"
    n_in, n_out = _sizes(f, "in"), _sizes(f, "out")
    work_bytes = 8 * (f.sz_w() + f.sz_iw()) + 8 * (f.sz_arg() + f.sz_res())
    memory = ", ".join(f"{o} -> {i}" for o, i in d.memory.items()) or "none"
    return f"""/* {p}.h -- generated by regen-workbench; do not edit.

   {d.summary}

   One sample: fill a {p}_in, call {p}_step, read {p}_out. Memory between samples
   (copy each result to its argument before the next call): {memory}.
   {p}_reset sets those arguments to their values at the start of the recorded trace.
   The step allocates nothing: all it needs is in {p}_work ({work_bytes} bytes in double),
   which the caller owns (static or on the stack); it is not re-entrant across threads sharing
   one work. Arrays are column-major. Returns 0 on success. casadi_real is double, or float
   where the package is compiled with -Dcasadi_real=float (the Makefile's float target). */
#ifndef {p.upper()}_H
#define {p.upper()}_H

#include "{fn}.h"

{_struct(f"{p}_in", d.inputs, n_in)}

{_struct(f"{p}_out", d.outputs, n_out)}

typedef struct {{
    const casadi_real* arg[{max(f.sz_arg(), 1)}];
    casadi_real* res[{max(f.sz_res(), 1)}];
    casadi_int iw[{max(f.sz_iw(), 1)}];
    casadi_real w[{max(f.sz_w(), 1)}];
}} {p}_work;

int {p}_step(const {p}_in* in, {p}_out* out, {p}_work* work);
void {p}_reset({p}_in* in);

#endif
"""


def _c_array(values: np.ndarray) -> str:
    return ", ".join(f"{v:.17g}" for v in values)


def _source(d: Deployment, fn: str, initial: dict[str, np.ndarray]) -> str:
    p = f"regen_{d.name}"
    f = d.function
    n_in = _sizes(f, "in")
    args = "\n".join(
        f"    work->arg[{i}] = {'&' if size == 1 else ''}in->{port.name};"
        for i, (port, size) in enumerate(zip(d.inputs, n_in, strict=True))
    )
    res = "\n".join(
        f"    work->res[{i}] = {'&' if size == 1 else ''}out->{port.name};"
        for i, (port, size) in enumerate(zip(d.outputs, _sizes(f, "out"), strict=True))
    )
    inits, resets = [], []
    for name, values in initial.items():
        inits.append(
            f"static const casadi_real init_{name}[{values.size}] = {{{_c_array(values)}}};"
        )
        size = n_in[[q.name for q in d.inputs].index(name)]
        target = f"&in->{name}" if size == 1 else f"in->{name}"
        resets.append(f"    memcpy({target}, init_{name}, sizeof init_{name});")
    return f"""/* {p}.c -- generated by regen-workbench; do not edit. */
#include <string.h>
#include "{p}.h"

{chr(10).join(inits)}

int {p}_step(const {p}_in* in, {p}_out* out, {p}_work* work) {{
{args}
{res}
    return {fn}(work->arg, work->res, work->iw, work->w, 0);
}}

void {p}_reset({p}_in* in) {{
{chr(10).join(resets) if resets else "    (void)in;"}
}}
"""


def _needs(d: Deployment) -> str:
    if not d.libraries:
        return "a C99 compiler and libm"
    names = ", ".join(f"lib{name}" for name in d.libraries)
    return (f"a C99 compiler, libm and the installed casadi's {names} with their headers "
            f"(the Makefile's CASADI_DIR, now {casadi_dir()})")  # fmt: skip


def _readme(d: Deployment, meta: dict, steps: int) -> str:
    p = f"regen_{d.name}"
    meta_lines = "\n".join(f"- {k}: `{v}`" for k, v in meta.items())
    return f"""# {p}

{d.summary}.

Generated by regen-workbench from the shared CasADi model; needs {_needs(d)}.

{meta_lines}

Build and check (the harness replays {steps} samples recorded from the Python controller and
compares every result to relative tolerance {d.tolerance:g}):

```sh
make && make check          # or: cmake -B build && cmake --build build && ctest --test-dir build
```

{_float_readme(d)}The step, its arguments, results, units and memory are documented in `{p}.h`.
"""


def _float_readme(d: Deployment) -> str:
    """The README's paragraph on the single-precision build's check."""
    unchecked = "".join(f"\n- `{name}`: {why}" for name, why in d.float_unchecked.items())
    if unchecked:
        unchecked = f" It is not judged on these results (their errors are printed):\n{unchecked}\n"
    return (
        f"`make check-float` replays the same samples through the single-precision build "
        f"and compares each result on its vector's largest magnitude over the trace, to "
        f"{d.float_tolerance:g}.{unchecked}\n"
    )


def up_to_date(out: Path, config: dict) -> bool:
    """``out`` holds the package of this configuration, every file as it was written."""
    manifest_path = out / "manifest.json"
    if not manifest_path.is_file():
        return False
    old = json.loads(manifest_path.read_text())
    return old.get("fingerprint") == fingerprint(config) and all(
        (out / name).is_file() and file_sha256(out / name) == sha
        for name, sha in old.get("files", {}).items()
    )


def write_package(
    deployment: Deployment, trace: Trace, out: Path, config: dict, meta: dict
) -> None:
    """Write the package to ``out``, each file atomically, the manifest last."""
    out.mkdir(parents=True, exist_ok=True)
    d, f = deployment, deployment.function
    fn, prefix = f.name(), f"regen_{deployment.name}"
    # the memory arguments' first recorded values
    offsets = np.cumsum([0, *_sizes(f, "in")])
    names = [q.name for q in d.inputs]
    initial = {
        name: trace.args[0, offsets[names.index(name)] : offsets[names.index(name) + 1]]
        for name in d.memory.values()
    }
    source, header = generated_source(f)
    for_float, why = float_build(d)
    files = {
        f"{fn}.c": GENERATED_PRAGMA + real_typed(patched(source, d.judged, d.limits)),
        f"{fn}.h": header,
        f"regen_{d.name}.h": _header(d, fn),
        f"regen_{d.name}.c": _source(d, fn, initial),
        "harness.c": template(
            "harness.c",
            prefix=prefix,
            n_in=int(trace.args.shape[1]),
            n_out=int(trace.results.shape[1]),
            tolerance=f"{d.tolerance:.3g}",
            tolerance_float=f"{d.float_tolerance:.3g}",
            n_ports=f.n_out(),
            float_checked=", ".join(
                str(int(f.name_out(i) not in d.float_unchecked)) for i in range(f.n_out())
            ),
            ports=", ".join(str(i) for i, n in enumerate(_sizes(f, "out")) for _ in range(n)),
        ),
        "Makefile": template("Makefile", prefix=prefix, function=fn, **make_links(d, prefix, why)),
        "CMakeLists.txt": template("CMakeLists.txt", prefix=prefix, function=fn, **cmake_links(d)),
        "README.md": _readme(d, meta, len(trace.args)),
    }
    files |= for_float
    for name, text in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(out / name) as tmp:
            tmp.write_text(text)
    write_trace(trace, out / "trace.bin")
    listed = {name: file_sha256(out / name) for name in [*files, "trace.bin"]}
    manifest = {"fingerprint": fingerprint(config), "config": config, "meta": meta,
                "files": listed, "float_refusal": why}  # fmt: skip
    with atomic_path(out / "manifest.json") as tmp:
        tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True, default=str) + "\n")


def float_refusal(out: Path) -> str | None:
    """Why the package at ``out`` has no single-precision build (None where ``make float``
    builds it), as its manifest says."""
    return json.loads((out / "manifest.json").read_text()).get("float_refusal")


def write_trace(trace: Trace, path: Path) -> None:
    """``trace`` as the harness reads it (atomically): the samples, the argument and the
    result sizes, then each sample's arguments and results, little-endian doubles."""
    head = np.array([len(trace.args), trace.args.shape[1], trace.results.shape[1]], dtype=float)
    rows = np.hstack([trace.args, trace.results]).ravel()
    with atomic_path(path) as tmp:
        np.concatenate([head, rows]).astype("<f8").tofile(tmp)


def real_typed(source: str) -> str:
    """``source`` computing in ``casadi_real`` throughout: CasADi's DAQP glue declares its
    arguments and bounds ``double`` (three lines), which a float build cannot pass."""
    head, define, body = source.partition("#define casadi_real double\n")
    return head + define + re.sub(r"\bdouble\b", "casadi_real", body)


def _dense(f: ca.Function) -> ca.Function:
    """``f`` with every result dense: the C structs hold full (column-major) arrays, while
    CasADi's C writes only a result's structural nonzeros."""
    args: list[Any] = f.sx_in() if f.is_a("SXFunction") else f.mx_in()
    results = [ca.densify(r) for r in f.call(args)]
    return ca.Function(f.name(), args, results, f.name_in(), f.name_out())


def generated_source(f: ca.Function) -> tuple[str, str]:
    """CasADi's C source and header for ``f`` (made dense)."""
    f = _dense(f)
    with tempfile.TemporaryDirectory() as tmp:
        generator = ca.CodeGenerator(f"{f.name()}.c", {"with_header": True})
        generator.add(f)
        generator.generate(tmp + "/")
        folder = Path(tmp)
        return (folder / f"{f.name()}.c").read_text(), (folder / f"{f.name()}.h").read_text()


def build(out: Path, real: str = DOUBLE) -> None:
    """``make`` in the package folder, in double or (``real`` FLOAT: ``make float``) single
    precision; raises CalledProcessError with the compiler's output."""
    target = ["float"] if real == FLOAT else []
    subprocess.run(["make", "-s", "-C", str(out), *target], check=True, capture_output=True,
                   text=True)  # fmt: skip


def _harness(out: Path, real: str) -> Path:
    return out / ("harness_float" if real == FLOAT else "harness")


def check(out: Path, repeats: int = 1, trace: Path | None = None, real: str = DOUBLE) -> dict:
    """Run the harness of precision ``real`` on the package's trace (or on ``trace``, another
    of its step's, written by :func:`write_trace`); its JSON line, plus ``ok`` (within the
    tolerance of that precision)."""
    proc = subprocess.run(
        [str(_harness(out, real)), str(trace or out / "trace.bin"), str(repeats)],
        capture_output=True,
        text=True,
    )
    if proc.returncode not in (0, 1):
        raise RuntimeError(f"harness failed ({proc.returncode}): {proc.stderr.strip()}")
    return json.loads(proc.stdout) | {"ok": proc.returncode == 0}


def code_bytes(out: Path, real: str = DOUBLE) -> dict[str, int] | None:
    """Bytes of code and static data (``size``'s text + data + bss) of the package's library
    and of its linked harness (the library, the solver libraries it links statically, libc's
    start-up); None where binutils' ``size`` is missing."""
    if shutil.which("size") is None:
        return None
    figures = {}
    for key, path, flags in (
        ("library", _library(out, real), ["-t"]),
        ("harness", _harness(out, real), []),
    ):
        lines = subprocess.run(["size", *flags, str(path)], capture_output=True, text=True,
                               check=True).stdout.splitlines()  # fmt: skip
        figures[key] = int(lines[-1].split()[3])  # the last line: the total's "dec" column
    return figures


def instructions(out: Path, repeats: int = 1, real: str = DOUBLE) -> dict[str, Any] | None:
    """Instructions of every step of the package's harness of precision ``real`` replaying
    its trace ``repeats`` times (the bench: once), counted by
    valgrind's callgrind (``--toggle-collect`` on the package's step function and a dump after
    each call, so each dump holds one step's count, the callees included): ``per_step``, and
    its mean, median and max. Deterministic for one binary and trace, unlike wall times. None
    where valgrind is not installed."""
    if shutil.which("valgrind") is None:
        return None
    step = f"{_library(out, DOUBLE).stem[3:]}_step"  # libregen_sdre.a -> regen_sdre_step
    with tempfile.TemporaryDirectory() as tmp:
        counts = Path(tmp) / "callgrind.out"
        proc = subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={counts}",
             f"--toggle-collect={step}", f"--dump-after={step}", "--dump-instr=no",
             str(_harness(out, real)), str(out / "trace.bin"), str(repeats)],
            capture_output=True, text=True,
            # symbols bound at load: else the first step also counts the dynamic linker
            # resolving libm's functions (measured: 5 723 more instructions on the SDRE's)
            env=os.environ | {"LD_BIND_NOW": "1"},
        )  # fmt: skip
        if proc.returncode not in (0, 1):  # 1: replayed, a result beyond the tolerance
            raise RuntimeError(f"callgrind failed ({proc.returncode}): {proc.stderr.strip()}")
        dumps = sorted(Path(tmp).glob("callgrind.out.*"), key=lambda p: int(p.suffix[1:]))
        per_step = np.array([_totals(path) for path in dumps], dtype=np.int64)
    return {
        "per_step": per_step.tolist(),
        "mean": float(per_step.mean()),
        "median": float(np.median(per_step)),
        "max": int(per_step.max()),
    }


def _library(out: Path, real: str) -> Path:
    """The package's static library of precision ``real`` (``make`` or ``make float`` builds
    it)."""
    double = next(p for p in out.glob("libregen_*.a") if not p.stem.endswith("_float"))
    return double.with_name(f"{double.stem}_float.a") if real == FLOAT else double


def _totals(dump: Path) -> int:
    """The instruction count of one callgrind dump (its ``totals:`` line)."""
    for line in dump.read_text().splitlines():
        if line.startswith("totals:"):
            return int(line.split()[1])
    raise ValueError(f"{dump}: no totals line")
