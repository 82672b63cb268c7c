"""CasADi Functions generated to C and compiled once, cached by the hash of their source."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca


def cache_dir() -> Path:
    """Where compiled Functions are kept: $REGEN_WORKBENCH_CACHE, else ~/.cache/regen-workbench."""
    root = os.environ.get("REGEN_WORKBENCH_CACHE")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "regen-workbench"


def compiled(f: ca.Function, optimisation: str = "-O2") -> ca.Function:
    """``f`` as generated C compiled with ``gcc`` at ``optimisation``, or ``f`` itself when
    there is no gcc.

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
        digest = hashlib.sha256(source.read_bytes()).hexdigest()[:20]
        folder = cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        library = folder / f"{name}-{digest}{optimisation}.so"
        if not library.exists():
            partial = Path(tmp) / "lib.so"
            subprocess.run(
                ["gcc", optimisation, "-shared", "-fPIC", "-o", str(partial), str(source), "-lm"],
                check=True,
                capture_output=True,
            )
            fd, staged = tempfile.mkstemp(dir=folder, suffix=".so.part")
            os.close(fd)
            shutil.copyfile(partial, staged)
            os.replace(staged, library)
    return ca.external(name, str(library))
