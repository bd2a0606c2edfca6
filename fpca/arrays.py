"""Array type aliases, and read_only: the read-only arrays that the package's immutable values hold."""

from __future__ import annotations

from typing import Any, TypeVar, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_Scalar = TypeVar("_Scalar", bound=np.generic)


@overload
def read_only(a: NDArray[_Scalar], dtype: None = None, *, copy: bool = True) -> NDArray[_Scalar]: ...
@overload
def read_only(a: ArrayLike, dtype: type[_Scalar], *, copy: bool = True) -> NDArray[_Scalar]: ...
@overload
def read_only(a: ArrayLike, dtype: None = None, *, copy: bool = True) -> NDArray[Any]: ...  # dtype of the values
def read_only(a: ArrayLike, dtype: type[np.generic] | None = None, *, copy: bool = True) -> NDArray[Any]:
    """``a`` as a read-only array: what frozen dataclasses and caches store, so their values cannot change.

    With ``copy=True`` (the default) a private copy, so that the caller's array stays theirs and writable.
    ``copy=False`` marks ``a`` itself read-only (when it is an array of ``dtype`` already): for an array the
    caller has just computed and no one else holds, such as a cached matrix, where a copy would only cost
    time and memory.

    Examples
    --------
    >>> x = read_only([1.0, 2.0])
    >>> x.flags.writeable
    False
    >>> y = np.zeros(2)
    >>> read_only(y, copy=False) is y, y.flags.writeable
    (True, False)
    """
    out = np.array(a, dtype=dtype, copy=True) if copy else np.asarray(a, dtype=dtype)
    out.setflags(write=False)
    return out
