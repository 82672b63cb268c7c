"""The one way every configuration file is read: parameter, sensor and brake files here; study,
fit and tune files in the workbench.

Each is a YAML mapping, read whole (:func:`read_mapping`), merged over its defaults mapping by
mapping (:func:`merged`), addressed by key paths (:func:`get_path`, :func:`set_path`) and
validated by its pydantic model; what is wrong is one paragraph naming the file, the key path
as the file spells it, the value given and what is allowed (:func:`validation_detail`), raised
as a :class:`ConfigError` of the file's kind.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError


class ConfigError(ValueError):
    """A configuration file that cannot be read or holds what is not allowed; the message is
    one paragraph naming the file, the key, the value and what is allowed."""


def read_mapping(
    path: Path | resources.abc.Traversable,
    error: type[ConfigError],
    what: str,
    label: str | None = None,
) -> dict[str, Any]:
    """The mapping a YAML file holds; ``error`` with one sentence naming the file (``label``,
    default its path) otherwise: missing, a folder, not YAML, not a mapping of ``what`` keys."""
    label = label or str(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise error(f"{label}: file not found.") from None
    except IsADirectoryError:
        raise error(f"{label}: is a folder, not a {what} file.") from None
    except yaml.YAMLError as exc:
        raise error(f"{label}: not valid YAML ({' '.join(str(exc).split())}).") from None
    if not isinstance(data, dict):
        raise error(f"{label}: expected a mapping of {what} keys, got {type(data).__name__}.")
    return data


def merged(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``override`` merged in, mapping by mapping (other values replaced)."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merged(out[key], value)
        else:
            out[key] = value
    return out


def get_path(data: Any, path: list[Any] | tuple[Any, ...]) -> tuple[bool, Any]:
    """(found, value) at the key path ``path`` through mappings and lists (a list index as an
    integer or its digits: ``Q.2``)."""
    node: Any = data
    for key in path:
        if isinstance(node, list | tuple):
            digits = isinstance(key, str) and key.isdigit()
            index = int(key) if digits or isinstance(key, int) else -1
            if not 0 <= index < len(node):
                return False, None
            node = node[index]
        elif isinstance(node, Mapping) and key in node:
            node = node[key]
        else:
            return False, None
    return True, node


def set_path(data: Any, path: list[str], value: Any) -> Any:
    """``data`` with the field at ``path`` set; a numeric key indexes a list (``Q.2``).
    Raises ValueError for an index that is not a whole number or is past the list's end."""
    head, *rest = path
    if isinstance(data, list | tuple):
        if not head.isdigit() or int(head) >= len(data):
            raise ValueError(
                f"index {head!r} is not one of the list's indices 0-{len(data) - 1}"
                if data
                else f"index {head!r}: the list is empty"
            )
        index = int(head)
        out_list = list(data)
        out_list[index] = set_path(out_list[index], rest, value) if rest else value
        return out_list
    out = dict(data or {})
    out[head] = set_path(out.get(head), rest, value) if rest else value
    return out


def _data_path(data: Any, loc: tuple[Any, ...]) -> tuple[Any, ...]:
    """``loc`` without the tags pydantic adds for a member of a tagged union (keys the data
    does not have, followed by a key it has), so the path names the file's own keys."""
    path: list[Any] = []
    node: Any = data
    for i, key in enumerate(loc):
        tag = isinstance(node, dict) and key not in node and i + 1 < len(loc)
        if tag and loc[i + 1] in node:
            continue
        path.append(key)
        found, node = get_path(node, (key,))
        if not found:
            return (*path, *loc[i + 1 :])
    return tuple(path)


def validation_detail(
    exc: ValidationError, data: Any, prefix: str = "", unknown_key: str | None = None
) -> str:
    """What is wrong, in one sentence: the key path (after ``prefix``), the value given, and what
    is allowed. ``unknown_key`` replaces pydantic's words for a key that is not allowed."""
    err = exc.errors()[0]
    loc = _data_path(data, tuple(err["loc"]))
    key = ".".join([prefix, *(str(k) for k in loc)] if prefix else [str(k) for k in loc])
    key = key or "(top level)"
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "missing":
        return f"key '{key}' is missing; it is required."
    if err["type"] == "extra_forbidden":
        return f"key '{key}' {unknown_key or f'is not allowed here ({msg.lower()})'}."
    found, value = get_path(data, loc)
    shown = f" = {value!r}" if found and loc and not isinstance(value, dict | list) else ""
    return f"'{key}'{shown} is not allowed: {msg}."
