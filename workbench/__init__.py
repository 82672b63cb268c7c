"""The workbench's Python API: the workflows the command line runs, returning typed results
(docs/python_api.md): ``workbench.run``, ``workbench.fit``, ``workbench.tune`` take the options
of their workflow's ``plan`` (and ``progress=``), ``workbench.codegen`` those of
:func:`workbench.workflows.deploy.codegen`. Each is imported when first used, so
``import workbench`` stays light."""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Callable
from typing import Any

# API name -> the workflow module whose plan and execute it runs
_WORKFLOWS = {"run": "workbench.workflows.study", "fit": "workbench.workflows.fit",
              "tune": "workbench.workflows.tune"}  # fmt: skip


def _workflow(module: Any) -> Callable[..., Any]:
    """``module.execute(module.plan(*args, **options), progress)`` with ``plan``'s signature."""

    @functools.wraps(module.plan)
    def call(*args: Any, progress: Any = None, **options: Any) -> Any:
        return module.execute(module.plan(*args, **options), progress)

    call.__doc__ = f"{module.__doc__}\n\nOptions as {module.__name__}.plan; returns its result."
    plan = inspect.signature(module.plan)
    progress = inspect.Parameter("progress", inspect.Parameter.KEYWORD_ONLY, default=None)
    returns = inspect.signature(module.execute).return_annotation
    call.__signature__ = plan.replace(  # type: ignore[attr-defined]
        parameters=[*plan.parameters.values(), progress], return_annotation=returns
    )
    return call


def __getattr__(name: str) -> Callable[..., Any]:
    if name == "codegen":
        return importlib.import_module("workbench.workflows.deploy").codegen
    if name not in _WORKFLOWS:
        raise AttributeError(f"module 'workbench' has no attribute {name!r}")
    call = globals()[name] = _workflow(importlib.import_module(_WORKFLOWS[name]))
    return call
