"""CasADi Functions generated to C and compiled once, cached by the hash of their source."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca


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
    if shutil.which("gcc") is None:
        return f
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
            links = [f"-l{lib}" for lib in libraries]
            paths = [f"-I{casadi_dir() / 'include'}", f"-L{casadi_dir()}",
                     f"-Wl,-rpath,{casadi_dir()}"] if libraries else []  # fmt: skip
            subprocess.run(
                ["gcc", optimisation, "-shared", "-fPIC", *paths, "-o", str(partial),
                 str(source), *links, "-lm"],
                check=True,
                capture_output=True,
            )  # fmt: skip
            fd, staged = tempfile.mkstemp(dir=folder, suffix=".so.part")
            os.close(fd)
            shutil.copyfile(partial, staged)
            os.replace(staged, library)
    return ca.external(name, str(library))
