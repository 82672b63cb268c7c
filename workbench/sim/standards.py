"""The standards' outputs of a run, computed from its time series like any other metric.

Numbers taken from the standards, with their source; what could not be confirmed here is
marked. FMVSS 126 (49 CFR 571.126, electronic stability control): the sine-with-dwell steer
(0.7 Hz, 0.5 s dwell at the second peak; :class:`workbench.sim.scenarios.SineWithDwell`); the
yaw rate 1.0 s after completion of steer at most 35 % of the first yaw-rate peak and 1.75 s
after at most 20 % (S5.2.1, S5.2.2 as commonly cited: NOT confirmed from the regulation's text
here); the CG's lateral displacement at least 1.83 m 1.07 s after the beginning of steer for
amplitudes of 5A and more (vehicles up to 3 500 kg). ISO 7975 (braking in a turn): the
yaw-rate ratio 1 s after brake onset against the steady value before it (the standard's
exact test conditions are not confirmed here).
"""

from __future__ import annotations

import numpy as np

G_STANDARD = 9.80665  # m/s^2, standard gravity: what "0.3 g" means
FMVSS126_YAW_RATIO_LIMITS = {1.0: 0.35, 1.75: 0.20}  # s after completion of steer: max ratio
FMVSS126_LATERAL_DISPLACEMENT_M = 1.83  # at least, at FMVSS126_DISPLACEMENT_TIME_S after BOS
FMVSS126_DISPLACEMENT_TIME_S = 1.07
ISO7975_RATIO_TIME_S = 1.0  # after brake onset
STEADY_WINDOW_S = 0.5  # the steady value before brake onset: its mean over this window


def value_at(t: np.ndarray, values: np.ndarray, at: float) -> float:
    """``values`` interpolated at time ``at`` [s]; NaN outside the trace."""
    t = np.asarray(t, dtype=float)
    if len(t) == 0 or at < t[0] - 1e-9 or at > t[-1] + 1e-9:
        return float("nan")
    return float(np.interp(at, t, values))


def first_yaw_peak(t: np.ndarray, r: np.ndarray, start: float, end: float, sign: float) -> float:
    """The first yaw-rate peak [rad/s]: the extreme of ``sign`` r between ``start`` and ``end``
    (the beginning of steer and its second peak), signed."""
    window = (np.asarray(t) >= start) & (np.asarray(t) <= end)
    if not window.any():
        return float("nan")
    values = np.asarray(r)[window]
    return float(values[np.argmax(sign * values)])


def lateral_displacement(
    t: np.ndarray, x: np.ndarray, y: np.ndarray, psi: np.ndarray, t0: float, after: float
) -> float:
    """The CG's displacement [m] ``after`` s past ``t0``, across the heading it had at ``t0``
    (> 0 to the left of it)."""
    x0, y0, psi0 = (value_at(t, v, t0) for v in (x, y, psi))
    x1, y1 = value_at(t, x, t0 + after), value_at(t, y, t0 + after)
    return float(-(x1 - x0) * np.sin(psi0) + (y1 - y0) * np.cos(psi0))


def sine_with_dwell_outputs(
    t: np.ndarray,
    r: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    psi: np.ndarray,
    start: float,
    frequency_hz: float,
    completion: float,
    sign: float = 1.0,
) -> dict[str, float]:
    """FMVSS 126's outputs: the yaw-rate ratios to the first peak at 1.0 s and 1.75 s after
    completion of steer, and the lateral displacement 1.07 s after the beginning of steer."""
    peak = first_yaw_peak(t, r, start, start + 0.75 / frequency_hz, sign)
    out = {"first_yaw_peak": peak}
    for after in FMVSS126_YAW_RATIO_LIMITS:
        out[f"yaw_ratio_{after:g}s"] = value_at(t, r, completion + after) / peak
    displacement = lateral_displacement(t, x, y, psi, start, FMVSS126_DISPLACEMENT_TIME_S)
    out["lateral_displacement_m"] = sign * displacement
    return out


def sine_with_dwell_verdict(outputs: dict[str, float], amplitude_A: float | None) -> bool:
    """Whether the outputs meet FMVSS 126 (the displacement only counts from 5A)."""
    ratios = all(
        abs(outputs[f"yaw_ratio_{after:g}s"]) <= limit
        for after, limit in FMVSS126_YAW_RATIO_LIMITS.items()
    )
    needs_displacement = amplitude_A is not None and amplitude_A >= 5.0
    moved = outputs["lateral_displacement_m"] >= FMVSS126_LATERAL_DISPLACEMENT_M
    return ratios and (moved or not needs_displacement)


def steady_before(t: np.ndarray, values: np.ndarray, onset: float) -> float:
    """The steady value of a signal before ``onset`` [s]: its mean over the
    :data:`STEADY_WINDOW_S` before it."""
    t = np.asarray(t)
    window = (t >= onset - STEADY_WINDOW_S) & (t <= onset)
    return float(np.mean(np.asarray(values)[window]))


def iso7975_yaw_ratio(t: np.ndarray, r: np.ndarray, brake_onset: float) -> float:
    """The yaw rate 1 s after brake onset over its steady value before the onset."""
    steady = steady_before(t, r, brake_onset)
    return value_at(t, r, brake_onset + ISO7975_RATIO_TIME_S) / steady


def settling_time(t: np.ndarray, error: np.ndarray, start: float, threshold: float) -> float:
    """Time [s] from ``start`` until ``|error|`` stays below ``threshold`` to the end of the
    trace; 0 if it never leaves it, NaN if it is above it at the end (never settled)."""
    t, error = np.asarray(t, dtype=float), np.abs(np.asarray(error, dtype=float))
    after = t >= start
    if not np.isfinite(start) or not after.any() or error[after][-1] >= threshold:
        return float("nan")
    above = np.flatnonzero(after & (error >= threshold))
    return 0.0 if above.size == 0 else float(t[above[-1] + 1] - start)
