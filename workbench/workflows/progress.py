"""How a workflow reports what it is doing: tasks it advances and lines it notes. The CLI
shows them with rich; the Python API's default says nothing."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol


class Progress(Protocol):
    """What a workflow reports to."""

    def task(self, name: str, total: int) -> Callable[[], None]:
        """A task of ``total`` steps; the callable advances it by one."""
        ...

    def note(self, line: str) -> None:
        """One line worth saying (a run set aside, a phase begun)."""
        ...


class Silent:
    """Reports nothing: the Python API's default."""

    def task(self, name: str, total: int) -> Callable[[], None]:
        """A task nobody watches."""
        return lambda: None

    def note(self, line: str) -> None:
        """Says nothing."""


class WorkflowError(Exception):
    """A workflow that cannot be carried out as asked (its options, its scheduler, its output
    folder); the message is one paragraph saying which and why."""
