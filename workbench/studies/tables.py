"""What the report's modules share: a table cell of a number, the plots' colours."""

from __future__ import annotations

import math
from typing import Any


def cell(value: Any, scale: float, fmt: str) -> str:
    """``value`` times ``scale`` in ``fmt``, or "–" where there is none (None or NaN)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return fmt.format(float(value) * scale)
