"""File helpers shared by every reader and writer: target checks, atomic writes, safe reads.

Every failure is an :class:`spatial_hinf.errors.InputError` that names the file, so a
damaged or foreign file never surfaces as a ``BadZipFile``, ``KeyError`` or
``JSONDecodeError`` from deep inside numpy.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ._validate import fail

__all__ = ["atomic_write", "digest", "output_path", "read_npz"]

#: Exceptions a damaged or foreign file raises inside numpy, zipfile, json or h5py readers.
READ_ERRORS = (OSError, ValueError, EOFError, KeyError, TypeError, IndexError,
               zipfile.BadZipFile, UnicodeDecodeError, json.JSONDecodeError)


def output_path(name: str, path: Any, suffix: str | None = None) -> Path:
    """Validate a file to be written: a non-empty name in an existing, writable directory.

    Parameters
    ----------
    name : str
        Argument name for messages.
    path : path-like
        The target.
    suffix : str, optional
        Appended when the name does not already end in it (e.g. ``".npz"``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        On an empty name, a directory, or a missing / unwritable parent directory.
    """
    if not isinstance(path, (str, os.PathLike)) or str(path).strip() == "":
        raise fail(name, "a file name", repr(path))
    p = Path(path)
    if p.is_dir() or p.name in ("", ".", ".."):
        raise fail(name, "a file name (not a directory)", str(p))
    if suffix is not None and p.suffix != suffix:
        p = p.with_suffix(p.suffix + suffix)
    parent = p.parent
    if not parent.is_dir():
        raise fail(name, "a file in an existing directory", f"no directory {str(parent)!r}")
    if not os.access(parent, os.W_OK):
        raise fail(name, "a file in a writable directory", f"{str(parent)!r} is not writable")
    return p


def atomic_write(path: Path, write: Callable[[Any], None], mode: str = "wb") -> Path:
    """Write through ``write(fh)`` to a temporary file in the same directory, then rename.

    A reader never sees a half-written file, and an existing file survives a failed write.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def read_npz(path: Any, what: str) -> dict[str, np.ndarray]:
    """Read every array of an ``.npz`` file eagerly (no pickles), or refuse naming the file.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file should be, for the message (e.g. ``"a file written by
        FeedforwardDesign.save"``).

    Returns
    -------
    dict of str to numpy.ndarray

    Raises
    ------
    InputError
        If the file is missing, not an ``.npz`` archive, truncated or damaged (zip CRC).
    """
    if not isinstance(path, (str, os.PathLike)) or str(path).strip() == "":
        raise fail("path", "a file name", repr(path))
    p = Path(path)
    if not p.is_file():
        raise fail("path", f"an existing file ({what})", f"no file {str(p)!r}")
    try:
        data = np.load(p, allow_pickle=False)
    except READ_ERRORS as exc:
        raise fail("path", what, f"{str(p)!r}, which cannot be read "
                   f"({type(exc).__name__}: {exc})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise fail("path", what, f"{str(p)!r}, a single .npy array, not an .npz archive")
    try:
        with data:
            return {k: data[k] for k in data.files}
    except READ_ERRORS as exc:
        raise fail("path", what, f"{str(p)!r}, which is damaged "
                   f"({type(exc).__name__}: {exc})") from None


def digest(value: Any) -> str:
    """SHA-256 of one stored field: an array (dtype, shape and bytes) or a JSON value."""
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    else:
        h = hashlib.sha256(json.dumps(value, sort_keys=True).encode())
    return h.hexdigest()
