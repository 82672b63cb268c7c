"""CasADi Functions generated to C and compiled once, cached by the hash of their source; and
:class:`Native`, such a library called through ctypes where the per-call cost matters."""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np


def cache_dir() -> Path:
    """Where compiled Functions are kept: $REGEN_WORKBENCH_CACHE, else ~/.cache/regen-workbench."""
    root = os.environ.get("REGEN_WORKBENCH_CACHE")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "regen-workbench"


def casadi_dir() -> Path:
    """The installed casadi package's folder: its ``include/`` and the solver libraries a
    compiled step may link (e.g. ``libdaqpstat.a``, ``libhpipm.so``, ``libblasfeo.so``)."""
    return Path(ca.__file__).parent


def casadi_flags(libraries: tuple[str, ...]) -> list[str]:
    """gcc's flags (after the sources) for C that calls the installed casadi's solver
    ``libraries``: its headers, the libraries and an rpath to them; none without libraries."""
    if not libraries:
        return []
    folder = casadi_dir()
    return [f"-I{folder / 'include'}", f"-L{folder}", *(f"-l{lib}" for lib in libraries),
            f"-Wl,-rpath,{folder}"]  # fmt: skip


def compiled(
    f: ca.Function,
    optimisation: str = "-O2",
    patch: Callable[[str], str] | None = None,
    libraries: tuple[str, ...] = (),
) -> ca.Function:
    """``f`` as generated C compiled with ``gcc`` at ``optimisation``, or ``f`` itself when
    there is no gcc. ``patch``: applied to the generated source before it is compiled;
    ``libraries``: the installed casadi's solver libraries the source calls (its headers and
    libraries are then on the compiler's paths).

    The same source always maps to the same library, so a study compiles each Function once;
    the library is written under a temporary name and renamed, so concurrent workers are safe.
    """
    library = compiled_library(f, optimisation, patch, libraries)
    return f if library is None else ca.external(f.name(), str(library))


def compiled_library(
    f: ca.Function,
    optimisation: str = "-O2",
    patch: Callable[[str], str] | None = None,
    libraries: tuple[str, ...] = (),
) -> Path | None:
    """:func:`compiled`'s shared library of ``f`` (None without gcc)."""
    if shutil.which("gcc") is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        name = f.name()
        cg = ca.CodeGenerator(f"{name}.c")
        cg.add(f)
        cg.generate(tmp + "/")
        source = Path(tmp) / f"{name}.c"
        if patch is not None:
            source.write_text(patch(source.read_text()))
        digest = hashlib.sha256(source.read_bytes()).hexdigest()[:20]
        folder = cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        library = folder / f"{name}-{digest}{optimisation}.so"
        if not library.exists():
            partial = Path(tmp) / "lib.so"
            subprocess.run(
                ["gcc", optimisation, "-shared", "-fPIC", "-o", str(partial), str(source),
                 *casadi_flags(libraries), "-lm"],
                check=True,
                capture_output=True,
            )  # fmt: skip
            fd, staged = tempfile.mkstemp(dir=folder, suffix=".so.part")
            os.close(fd)
            shutil.copyfile(partial, staged)
            os.replace(staged, library)
    return library


_INT = ctypes.c_longlong  # casadi_int of the generated code (long long int)


class Native:
    """A Function with dense inputs and outputs, called as its compiled C through ctypes:
    numpy (or float) arguments in, one float array per output (column-major, flat) out. A
    CasADi Function call from Python costs tens of µs beyond what it computes (its arguments
    converted to DM and back); this one a few (``benchmarks/loop_overhead.py``: the plant's
    interval 132 -> 66 µs on one host). Without gcc it calls the Function itself.

    Single-threaded: its work arrays are its own, and each call's outputs are fresh copies."""

    def __init__(self, f: ca.Function, optimisation: str = "-O2") -> None:
        for i in range(f.n_in()):
            if not f.sparsity_in(i).is_dense():
                raise ValueError(f"{f.name()}: input {f.name_in(i)} is not dense")
        for i in range(f.n_out()):
            if not f.sparsity_out(i).is_dense():
                raise ValueError(f"{f.name()}: output {f.name_out(i)} is not dense")
        self.function = f
        self.n_in = [f.nnz_in(i) for i in range(f.n_in())]
        self.n_out = [f.nnz_out(i) for i in range(f.n_out())]
        library = compiled_library(f, optimisation)
        self._lib = None if library is None else ctypes.CDLL(str(library))
        if self._lib is None:
            return
        name = f.name()
        sizes = [_INT() for _ in range(4)]
        getattr(self._lib, f"{name}_work")(*(ctypes.byref(v) for v in sizes))
        n_arg, n_res, n_iw, n_w = (v.value for v in sizes)
        self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(n_w, 1))
        self._inputs = [np.zeros(n) for n in self.n_in]
        self._outputs = [np.zeros(n) for n in self.n_out]
        pointer = ctypes.POINTER(ctypes.c_double)
        self._arg = (pointer * max(n_arg, 1))(*(a.ctypes.data_as(pointer) for a in self._inputs))
        self._res = (pointer * max(n_res, 1))(*(r.ctypes.data_as(pointer) for r in self._outputs))
        self._call = getattr(self._lib, name)
        self._call.restype = ctypes.c_int
        self._call.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                               ctypes.c_int]  # fmt: skip
        self._mem = getattr(self._lib, f"{name}_checkout")()
        self._iw_p, self._w_p = self._iw.ctypes.data, self._w.ctypes.data

    def __call__(self, *args: Any) -> tuple[np.ndarray, ...]:
        """The outputs at ``args`` (each an array of its output's entries, column-major)."""
        if self._lib is None:
            out = self.function.call(list(args))
            return tuple(np.asarray(o).ravel(order="F") for o in out)
        for buffer, value, n in zip(self._inputs, args, self.n_in, strict=True):
            buffer[:] = np.ravel(np.asarray(value, dtype=float), order="F") if n > 1 else value
        if self._call(self._arg, self._res, self._iw_p, self._w_p, self._mem):
            raise RuntimeError(f"{self.function.name()} failed")
        return tuple(r.copy() for r in self._outputs)
