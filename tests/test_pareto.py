"""Pareto fronts: the front is exactly the undominated runs; the report draws it for sweeps."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.studies.pareto import pareto_mask

POINTS = st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), min_size=1, max_size=25)


def sweep_front(points) -> set[tuple[int, int]]:
    """The front by a sweep line, not by pairwise dominance: in order of deviation, a point is
    on the front when its energy is the best of its deviation and beats every point of
    smaller deviation."""
    best_before = float("-inf")
    front = set()
    for d in sorted({p[0] for p in points}):
        top = max(p[1] for p in points if p[0] == d)
        if top > best_before:
            front.add((d, top))
            best_before = top
    return front


@given(POINTS)
@settings(max_examples=200, deadline=None)
def test_front_is_what_a_sweep_line_finds(points):
    d, e = (np.array(v, dtype=float) for v in zip(*points, strict=True))
    mask = pareto_mask(d, e)
    assert {p for p, m in zip(points, mask, strict=True) if m} == sweep_front(points)
    front = sorted({p for p, m in zip(points, mask, strict=True) if m})
    # along the front, more deviation buys strictly more energy
    assert all(a[1] < b[1] for a, b in itertools.pairwise(front))


def test_a_known_front():
    deviation = np.array([1.0, 2.0, 3.0, 2.5, 4.0])
    energy = np.array([10.0, 20.0, 30.0, 15.0, 30.0])
    assert pareto_mask(deviation, energy).tolist() == [True, True, True, False, False]
