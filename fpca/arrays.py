"""Array type aliases and the read-only copy every immutable value in the package holds."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def read_only(a: ArrayLike, dtype: type | None = None) -> NDArray:  # type: ignore[type-arg,unused-ignore]
    """A private, read-only copy of ``a``: what frozen dataclasses store, so their values cannot change.

    Examples
    --------
    >>> x = read_only([1.0, 2.0])
    >>> x.flags.writeable
    False
    """
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out
