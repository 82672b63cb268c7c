"""Pareto fronts: the front is exactly the undominated runs; the report draws it for sweeps."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.pareto import pareto_mask

POINTS = st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), min_size=1, max_size=25)


def dominates(a, b) -> bool:
    """a has no more deviation and no less energy, one of them strictly."""
    return a[0] <= b[0] and a[1] >= b[1] and (a[0] < b[0] or a[1] > b[1])


@given(POINTS)
@settings(max_examples=200, deadline=None)
def test_front_is_the_undominated_set_and_covers_the_rest(points):
    d, e = (np.array(v, dtype=float) for v in zip(*points, strict=True))
    mask = pareto_mask(d, e)
    front = [p for p, m in zip(points, mask, strict=True) if m]
    for p, on_front in zip(points, mask, strict=True):
        beaten = any(dominates(q, p) for q in points)
        assert on_front == (not beaten)
        if not on_front:  # every run off the front is beaten by one on it (finite set)
            assert any(dominates(q, p) for q in front)
    assert mask.any()


def test_a_known_front():
    deviation = np.array([1.0, 2.0, 3.0, 2.5, 4.0])
    energy = np.array([10.0, 20.0, 30.0, 15.0, 30.0])
    assert pareto_mask(deviation, energy).tolist() == [True, True, True, False, False]
