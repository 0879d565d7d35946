"""Frame times: which frame of a clip a moment [s] falls on, with one tolerance for float noise."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

TIME_TOLERANCE_S = 1e-9  # float noise below this [s] never moves a result to another frame


def first_frame_at(times: Sequence[float] | np.ndarray, t: float) -> int | None:
    """Index of the first frame captured at or after ``t`` [s] in ``times`` (ascending); None when ``t`` is after
    the last frame: the clip ended before that moment, and no frame of it meets what arrives then."""
    i = int(np.searchsorted(np.asarray(times), t - TIME_TOLERANCE_S))
    return i if i < len(times) else None
