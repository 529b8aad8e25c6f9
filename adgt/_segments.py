"""Reductions over the segments of a CSR pointer: segment g is ``x[ptr[g]:ptr[g + 1]]``.

The package keeps per-state lists (blue's actions, a chain's rows, a block's games' columns) as
flat arrays with a CSR pointer ``ptr`` (G + 1,); these are the reductions over them, NumPy's
``reduceat`` at ``ptr[:-1]`` (the same doubles). Every segment must be non-empty: ``reduceat``
gives ``x[ptr[g]]`` for an empty one.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import DTypeLike, NDArray

__all__ = ["first_in_segment", "segment_any", "segment_max", "segment_min", "segment_sum"]


def segment_sum(x: NDArray, ptr: NDArray[np.int64], dtype: DTypeLike = None) -> NDArray:
    """The sum of each segment (in ``dtype``, default: x's)."""
    return np.add.reduceat(x, ptr[:-1], dtype=dtype)


def segment_max(x: NDArray, ptr: NDArray[np.int64]) -> NDArray:
    """The maximum of each segment."""
    return np.maximum.reduceat(x, ptr[:-1])


def segment_min(x: NDArray, ptr: NDArray[np.int64]) -> NDArray:
    """The minimum of each segment, along the last axis of x."""
    return np.minimum.reduceat(x, ptr[:-1], axis=-1)


def segment_any(x: NDArray[np.bool_], ptr: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Whether each segment holds a True."""
    return np.logical_or.reduceat(x, ptr[:-1])


def first_in_segment(x: NDArray[np.bool_], ptr: NDArray[np.int64]) -> NDArray[np.int64]:
    """Global index of the first True of each segment (-1 where none)."""
    big = np.iinfo(np.int64).max
    first = segment_min(np.where(x, np.arange(x.size), big), ptr)
    return np.where(first == big, -1, first).astype(np.int64)[:ptr.size - 1]
