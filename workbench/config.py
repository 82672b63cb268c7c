"""Building blocks of the typed configuration: strict frozen models and ``kind`` tags."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Discriminator


class Strict(BaseModel):
    """Frozen, unknown keys forbidden, every number finite (a NaN or an infinity in a study,
    fit or tune file is a mistake, reported with its field, never a run)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


def by_kind(default: str = "") -> Discriminator:
    """A union discriminator on the ``kind`` key (of a mapping or a model), ``default`` where
    there is none; an unknown kind is reported with the kinds allowed."""

    def kind(value: object) -> str:
        if isinstance(value, dict):
            return str(value.get("kind", default))
        return str(getattr(value, "kind", default))

    return Discriminator(kind)
