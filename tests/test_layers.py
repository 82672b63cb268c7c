"""Imports point one way: workbench -> controllers -> models; inside the workbench, studies and
deploy -> sim, search -> studies (never back), the workflows over all of them, and nothing
below the command line imports it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# package -> the packages of this project it must not import
FORBIDDEN = {
    "models": ("controllers", "workbench"),
    "controllers": ("workbench",),
    "workbench/sim": (
        "workbench.studies",
        "workbench.deploy",
        "workbench.cli",
        "workbench.workflows",
    ),
    "workbench/studies": (
        "workbench.search",
        "workbench.deploy",
        "workbench.cli",
        "workbench.workflows",
    ),
    "workbench/search": ("workbench.deploy", "workbench.cli", "workbench.workflows"),
    "workbench/deploy": ("workbench.cli", "workbench.workflows"),
    "workbench/workflows": ("workbench.cli",),
}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_module_imports_upward(package):
    offenders = [
        f"{path.relative_to(ROOT)} imports {name}"
        for path in sorted((ROOT / package).rglob("*.py"))
        for name in _imports(path)
        if any(name == bad or name.startswith(bad + ".") for bad in FORBIDDEN[package])
    ]
    assert not offenders, offenders
