"""Argument checks of the evaluation functions: each names the argument and what was expected."""

from __future__ import annotations

import math

import numpy as np

from stoneline.errors import InvalidParameterError


def rows_of_three(name: str, arr, dtype=None, rows: str = "n") -> np.ndarray:
    """``arr`` as an (``rows``, 3) array (an empty one is (0, 3)), or InvalidParameterError."""
    a = np.asarray(arr, dtype=dtype)
    if a.ndim == 1 and a.size == 0:
        a = a.reshape(0, 3)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidParameterError(f"{name}: expected an ({rows}, 3) array, got shape {np.shape(arr)}")
    return a


def as_points(name: str, arr, allow_empty: bool = True) -> np.ndarray:
    """``arr`` as a finite (n, 3) float64 array, or InvalidParameterError."""
    a = rows_of_three(name, arr, np.float64)
    if not allow_empty and a.shape[0] == 0:
        raise InvalidParameterError(f"{name}: expected at least one row, got 0")
    if not np.isfinite(a).all():
        bad = int((~np.isfinite(a).all(axis=1)).sum())
        raise InvalidParameterError(f"{name}: {bad} row(s) contain NaN or inf")
    return a


def as_1d(name: str, arr) -> np.ndarray:
    a = np.asarray(arr)
    if a.ndim != 1:
        raise InvalidParameterError(
            f"{name}: expected a 1-d array, got shape {a.shape}"
        )
    return a


def check_same_length(name_a: str, a: np.ndarray, name_b: str, b: np.ndarray):
    if a.shape[0] != b.shape[0]:
        raise InvalidParameterError(
            f"{name_b}: length {b.shape[0]} does not match {name_a} "
            f"(length {a.shape[0]})"
        )


def check_angle(angle_deg) -> float:
    try:
        ang = float(angle_deg)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"angle_deg: expected a number in (0, 180), got {angle_deg!r}"
        ) from None
    if not (0.0 < ang < 180.0):
        raise InvalidParameterError(
            f"angle_deg: expected a number in (0, 180), got {angle_deg!r}"
        )
    return ang


def check_tol(tol) -> float:
    try:
        t = float(tol)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"tol: expected a finite number > 0, got {tol!r}"
        ) from None
    if not (math.isfinite(t) and t > 0.0):
        raise InvalidParameterError(f"tol: expected a finite number > 0, got {tol!r}")
    return t


def check_positive(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if not (math.isfinite(x) and x > 0.0):
        raise InvalidParameterError(
            f"{name}: expected a finite number > 0, got {value!r}"
        )
    return x
