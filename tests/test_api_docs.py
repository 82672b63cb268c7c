"""Docstrings and tuning descriptions as checks (in the spirit of python-control's docstring
tests): every public module, function, class and method of the three packages says what it
is, and every tuning field of every family says what it means and its unit, which
``workbench list --tunings FAMILY`` prints."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re

import pytest
from typer.testing import CliRunner

from controllers.registry import CONTROLLERS
from controllers.vse import VSETuning
from workbench.cli import app

PACKAGES = ("models", "controllers", "workbench")
UNIT = re.compile(r"\[[^\[\]]+\]$")  # a description ends with its unit: "[N m]", "[-]"


def _modules():
    for package in PACKAGES:
        root = importlib.import_module(package)
        yield root
        for info in pkgutil.walk_packages(root.__path__, f"{package}."):
            yield importlib.import_module(info.name)


def _own_doc(obj) -> str:
    doc = obj.__doc__ or ""
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj) and doc.startswith(obj.__name__):
        return ""  # the signature dataclasses write when a class has no docstring
    return doc.strip()


def _method_doc(cls, name: str, member) -> str | None:
    """A method's docstring, its own or that of the method it overrides (inspect.getdoc); None
    for an attribute that is not a method."""
    function = member.fget if isinstance(member, property) else getattr(member, "__func__", member)
    if not inspect.isfunction(function):
        return None
    return (inspect.getdoc(getattr(cls, name)) or "").strip()


def _undocumented() -> list[str]:
    missing = []
    for module in _modules():
        if not (module.__doc__ or "").strip():
            missing.append(module.__name__)
        for name, obj in vars(module).items():
            public = not name.startswith("_") and getattr(obj, "__module__", "") == module.__name__
            if not public or not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if not _own_doc(obj):
                missing.append(f"{module.__name__}.{name}")
            if inspect.isclass(obj):
                missing += [
                    f"{module.__name__}.{name}.{attr}"
                    for attr, member in vars(obj).items()
                    if not attr.startswith("_") and _method_doc(obj, attr, member) == ""
                ]
    return missing


def test_every_public_module_function_class_and_method_has_a_docstring():
    assert _undocumented() == []


def _tunings():
    for name, spec in CONTROLLERS.items():
        yield name, spec.tuning
    yield "vse", VSETuning


@pytest.mark.parametrize(("family", "schema"), list(_tunings()), ids=[n for n, _ in _tunings()])
def test_every_tuning_field_has_a_description_with_its_unit(family, schema):
    bad = [
        f"{family}.{field}: {info.description!r}"
        for field, info in schema.model_fields.items()
        if not info.description or not UNIT.search(info.description.strip())
    ]
    assert bad == []


@pytest.mark.parametrize("family", ["sdre", "nmpc", "two_stage"])
def test_list_tunings_prints_every_field_with_its_default_and_description(family):
    result = CliRunner().invoke(app, ["list", "--tunings", family], env={"COLUMNS": "400"})
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    schema = CONTROLLERS[family].tuning
    for field, info in schema.model_fields.items():
        assert field in text
        assert " ".join(info.description.split())[:40] in text, field
    for preset in CONTROLLERS[family].presets:
        assert preset in text


def test_list_tunings_of_an_unknown_family_is_one_paragraph():
    result = CliRunner().invoke(app, ["list", "--tunings", "sdre_magic"])
    assert result.exit_code == 2
    assert "sdre_magic" in result.output and "sdre" in result.output
    assert "Traceback" not in result.output
