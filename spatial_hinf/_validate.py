"""Argument validation shared by every module (one place, one message style).

All helpers raise :class:`spatial_hinf.errors.InputError` with a message of
the form ``"<name>: expected <what>, found <what>"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import InputError

__all__ = ["as_array", "as_points", "check_positive", "fail", "readonly"]


def fail(name: str, expected: str, found: Any) -> InputError:
    """Build the standard :class:`InputError` (to be raised by the caller)."""
    return InputError(f"{name}: expected {expected}, found {found}")


def _describe(a: np.ndarray) -> str:
    return f"array of shape {a.shape} and dtype {a.dtype}"


def as_array(
    name: str,
    value: Any,
    *,
    ndim: int | Sequence[int] | None = None,
    shape: Sequence[int | None] | None = None,
    complex_ok: bool = False,
    finite: bool = True,
) -> np.ndarray:
    """Convert ``value`` to a float (or complex) array and validate it.

    Parameters
    ----------
    name : str
        Argument name used in error messages.
    value : array_like
        The value to convert.
    ndim : int or sequence of int, optional
        Allowed number(s) of dimensions.
    shape : sequence of int or None, optional
        Required shape; ``None`` entries are free.
    complex_ok : bool
        Allow complex values (result is ``complex128``), else ``float64``.
    finite : bool
        Require all entries finite (no NaN/inf).

    Returns
    -------
    numpy.ndarray
        A new C-contiguous array (never a view of the caller's data).

    Raises
    ------
    InputError
        If the value is not numeric, has the wrong shape or is not finite.
    """
    try:
        a = np.array(value, dtype=complex if complex_ok else None, copy=True)
    except (TypeError, ValueError) as exc:
        raise fail(name, "a numeric array", f"{type(value).__name__} ({exc})") from None
    if a.dtype == object or not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
        raise fail(name, "a numeric array", _describe(a))
    if np.iscomplexobj(a) and not complex_ok:
        if np.any(np.imag(a) != 0):
            raise fail(name, "real values", "complex values")
        a = np.real(a)
    a = np.ascontiguousarray(a, dtype=complex if complex_ok else float)
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if a.ndim not in allowed:
            raise fail(name, f"{' or '.join(map(str, allowed))}-D array", _describe(a))
    if shape is not None:
        if a.ndim != len(shape) or any(
            s is not None and s != t for s, t in zip(shape, a.shape, strict=False)):
            want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
            raise fail(name, f"shape {want}", f"shape {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        bad = int(np.size(a) - np.count_nonzero(np.isfinite(a)))
        raise fail(name, "finite values", f"{bad} NaN/inf entries")
    return a


def as_points(name: str, value: Any, n: int | None = None) -> np.ndarray:
    """Validate an ``(n_points, 2)`` array of planar coordinates in metres."""
    return as_array(name, value, shape=(n, 2))


def check_positive(name: str, value: Any, *, strict: bool = True) -> float:
    """Validate a finite (strictly) positive scalar and return it as float."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise fail(name, "a real scalar", repr(value)) from None
    if not np.isfinite(v) or (v <= 0 if strict else v < 0):
        raise fail(name, "a finite " + ("positive" if strict else "non-negative") + " number", v)
    return v


def readonly(a: np.ndarray) -> np.ndarray:
    """Mark an array read-only (used by frozen dataclasses) and return it."""
    a.setflags(write=False)
    return a
