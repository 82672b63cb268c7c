"""Building blocks of the typed configuration: strict frozen models and ``kind`` tags."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Discriminator


class Strict(BaseModel):
    """Frozen, unknown keys forbidden."""

    model_config = ConfigDict(frozen=True, extra="forbid")


def by_kind(default: str = "") -> Discriminator:
    """A union discriminator on the ``kind`` key (of a mapping or a model), ``default`` where
    there is none; an unknown kind is reported with the kinds allowed."""

    def kind(value: object) -> str:
        if isinstance(value, dict):
            return str(value.get("kind", default))
        return str(getattr(value, "kind", default))

    return Discriminator(kind)
