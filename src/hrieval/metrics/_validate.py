"""Boundary checks shared by the metrics modules: shapes, dtypes and finiteness of input arrays.

Every check returns a contiguous float64 (or bool) view of its input and raises :class:`HrievalError` with a
message stating the shape received and the shape expected (docs/conventions.md, "Code conventions"). The
checks are written for speed — they are called once per plan in the live loop — so they avoid ``np.linalg``
and build no temporaries beyond one ``isfinite`` pass.
"""

from __future__ import annotations

from typing import get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrieval.errors import HrievalError, unknown_name


def choice(kind: str, value: str, literal: object) -> str:
    """Check that ``value`` is one of the strings of a ``Literal`` type; return it.

    The message lists the accepted values, e.g. ``unknown distance 'l3'; valid distances: l1, l2``.
    """
    valid = get_args(literal)
    if value not in valid:
        raise HrievalError(unknown_name(kind, value, valid))
    return value


def finite(name: str, arr: NDArray) -> None:
    """Raise unless every element of ``arr`` is finite."""
    if not np.isfinite(arr).all():
        raise HrievalError(f"{name} of shape {arr.shape} contains NaN or inf; expected finite values")


def float_2d(
    name: str,
    value: ArrayLike,
    *,
    cols: int | None = None,
    cols_label: str = "dof",
    check_finite: bool = True,
) -> NDArray:
    """Return ``value`` as an (N, cols) float64 array (of finite numbers, with ``check_finite``).

    ``cols=None`` accepts any number of columns ≥ 1 (the joint-space case, labelled ``cols_label``).
    """
    arr = np.asarray(value, dtype=np.float64)
    expected = f"(N, {cols if cols is not None else cols_label})"
    if arr.ndim != 2 or (cols is not None and arr.shape[1] != cols) or arr.shape[1] == 0:
        raise HrievalError(f"{name} has shape {arr.shape}; expected {expected} float64")
    if check_finite:
        finite(name, arr)
    return arr


def float_1d(
    name: str, value: ArrayLike, *, n: int | None = None, allow_inf: bool = False, check_finite: bool = True
) -> NDArray:
    """Return ``value`` as an (N,) float64 array (length ``n`` when given).

    With ``check_finite``, NaN is refused, and inf too unless ``allow_inf``.
    """
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        raise HrievalError(f"{name} has shape {arr.shape}; expected ({n if n is not None else 'N'},) float64")
    if not check_finite:
        return arr
    if np.isnan(arr).any() if allow_inf else not np.isfinite(arr).all():
        what = "NaN" if allow_inf else "NaN or inf"
        raise HrievalError(f"{name} of shape {arr.shape} contains {what}; expected numbers")
    return arr


def bool_1d(name: str, value: ArrayLike, *, n: int) -> NDArray:
    """Return ``value`` as an (n,) bool array; other dtypes are refused, not cast (0.5 is not a bool)."""
    arr = np.asarray(value)
    if arr.dtype != np.bool_:
        raise HrievalError(f"{name} has dtype {arr.dtype}; expected bool of shape ({n},)")
    if arr.shape != (n,):
        raise HrievalError(f"{name} has shape {arr.shape}; expected ({n},) bool")
    return arr
