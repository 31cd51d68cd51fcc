"""Settle times that a single stray sample does not spoil.

The strict settle time (``simulate.settle_time``) is the first time after which ``|err|`` stays
below a bound to the end of the run. On measured telemetry one late sample is enough to move it:
after a 91 ms gap in the demo's telemetry, one x_e sample jumped to 0.13 m and the strict figure
became 41.9 s for an x_e that had settled at 12 s.

Definition used here (the "robust settle time", T_s):

    T_s = the first sample time after which every excursion of |err| to ``>= bound`` is
          *isolated*: shorter than ``max_excursion_s`` (default 0.2 s), measured from its first
          sample outside the band to the first sample back inside it;
          None when the last sample is outside the band (not settled at the end).

An excursion that lasts longer than ``max_excursion_s`` is a real departure and counts. With no
excursions at all T_s equals the strict settle time, so noise-free simulations give the same
figures under both definitions. Pure numpy: no I/O.
"""

from __future__ import annotations

import numpy as np

MAX_EXCURSION_S = 0.2  # excursions outside the band shorter than this are ignored (s)


def excursions(t: np.ndarray, outside: np.ndarray) -> list[tuple[int, int]]:
    """Runs of consecutive samples outside the band, as (first index, index after the run)."""
    idx = np.flatnonzero(outside)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.concatenate(([idx[0]], idx[breaks + 1]))
    ends = np.concatenate((idx[breaks] + 1, [idx[-1] + 1]))
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def robust_settle_time(
    t: np.ndarray, err: np.ndarray, bound: float, max_excursion_s: float = MAX_EXCURSION_S
) -> float | None:
    """T_s of the module docstring: settle time of ``|err| < bound``, ignoring short excursions.

    Parameters
    ----------
    t : sample times (s), increasing.
    err : the error at those times (any unit; ``bound`` in the same unit).
    bound : half-width of the band.
    max_excursion_s : longest excursion outside the band that is still ignored (s).

    Returns
    -------
    float or None
        The settle time (s), or None when ``|err|`` is outside the band at the last sample.
    """
    t = np.asarray(t, dtype=float)
    outside = ~(np.abs(np.asarray(err, dtype=float)) < bound)
    if t.size == 0 or outside[-1]:
        return None
    settle = float(t[0])
    for first, after in excursions(t, outside):
        if first == 0 or t[after] - t[first] > max_excursion_s:
            settle = float(t[after])
    return settle


def rms(values: np.ndarray) -> float:
    """Root mean square (same unit as ``values``)."""
    v = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(v**2))) if v.size else float("nan")
