"""Design studies: run a design function over a parameter grid, serially or in parallel.

The paper's design choices -- preview length ``tau``, error weight ``W_e`` and the
reference weight ``W_r0`` of eq. (9) (Sec. 4.2 and 5.2) -- are a small design space
best explored by evaluating every combination and looking at the trade-offs.
:func:`sweep` does exactly that and nothing more: it calls ``design_fn(**point)``
for every point of a grid, on any :class:`concurrent.futures.Executor` (or a
``dask.distributed.Client``), and returns the outcome as a table,
:class:`SweepResult`. A point that fails is recorded with its error and traceback;
it never stops the others and is never silently dropped.

Examples
--------
>>> from spatial_hinf import FreeFreePlate
>>> from spatial_hinf.sweep import sweep
>>> def first_mode(thickness):
...     p = FreeFreePlate(0.46, 0.36, thickness, E=70e9, nu=0.33, density=2700.0, order=8)
...     return {"f1_hz": p.omega(4)[3] / 6.283185307179586}
>>> res = sweep(first_mode, {"thickness": [0.02, 0.025]})
>>> [round(r["f1_hz"]) for r in res.records]  # doctest: +SKIP
[394, 493]
"""

from __future__ import annotations

import itertools
import time
import traceback as _traceback
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import CancelledError, Executor
from dataclasses import dataclass, field
from typing import Any

from ._validate import fail

__all__ = ["sweep", "SweepResult", "RESERVED_COLUMNS"]

#: Columns :func:`sweep` adds to every record (parameter names may not use them).
RESERVED_COLUMNS = ("value", "ok", "error", "traceback", "wall_time")


class _Record(dict):
    """A read-only ``dict``: one row of a :class:`SweepResult`."""

    def _readonly(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("SweepResult records are read-only; copy with dict(record)")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _readonly  # type: ignore[assignment]
    __ior__ = _readonly  # type: ignore[assignment]

    def __reduce__(self) -> tuple[Any, ...]:
        return (_Record, (dict(self),))

    def __copy__(self) -> _Record:
        return self

    def __deepcopy__(self, memo: dict) -> _Record:
        import copy

        return _Record(copy.deepcopy(dict(self), memo))


def _run_point(design_fn: Callable[..., Any], point: dict[str, Any]) -> dict[str, Any]:
    """Evaluate one point where the executor runs it; never raises for the design's errors."""
    t0 = time.perf_counter()
    try:
        value = design_fn(**point)
    except Exception as exc:  # noqa: BLE001 - every design error is data for the table
        return {"ok": False, "value": None, "error": f"{type(exc).__name__}: {exc}",
                "traceback": _traceback.format_exc(), "wall_time": time.perf_counter() - t0}
    return {"ok": True, "value": value, "error": None, "traceback": None,
            "wall_time": time.perf_counter() - t0}


def _expand_grid(grid: Any) -> list[dict[str, Any]]:
    """Validate ``grid`` and return the list of points (Cartesian product for a mapping)."""
    if isinstance(grid, Mapping):
        if not grid:
            raise fail("grid", "a non-empty dict of lists or list of dicts", "an empty dict")
        keys = list(grid)
        axes = []
        for k in keys:
            if not isinstance(k, str) or not k.isidentifier():
                raise fail("grid", "parameter names that are valid identifiers", repr(k))
            v = grid[k]
            if isinstance(v, (str, bytes, Mapping)) or not isinstance(v, Iterable):
                raise fail(f"grid[{k!r}]", "a list of values (dict of lists = Cartesian product)",
                           type(v).__name__)
            v = list(v)
            if not v:
                raise fail(f"grid[{k!r}]", "at least one value", "an empty list")
            axes.append(v)
        points = [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*axes)]
    elif isinstance(grid, (str, bytes)) or not isinstance(grid, Iterable):
        raise fail("grid", "a list of dicts or a dict of lists", type(grid).__name__)
    else:
        points = list(grid)
        if not points:
            raise fail("grid", "a non-empty list of dicts", "an empty list")
        for i, p in enumerate(points):
            if not isinstance(p, Mapping):
                raise fail(f"grid[{i}]", "a dict of parameters", type(p).__name__)
            for k in p:
                if not isinstance(k, str) or not k.isidentifier():
                    raise fail(f"grid[{i}]", "parameter names that are valid identifiers",
                               repr(k))
        points = [dict(p) for p in points]
    for i, p in enumerate(points):
        bad = sorted(set(p) & set(RESERVED_COLUMNS))
        if bad:
            raise fail(f"grid[{i}]", f"parameter names other than {RESERVED_COLUMNS}", bad)
    return points


def _make_record(point: dict[str, Any], out: dict[str, Any]) -> _Record:
    row: dict[str, Any] = dict(point)
    value = out["value"]
    if not out["ok"]:
        pass  # a failed point has no value columns; .column() gives None there
    elif isinstance(value, Mapping):
        for k, v in value.items():
            key = str(k)
            if key in row or key in RESERVED_COLUMNS:
                key = f"value.{key}"
            row[key] = v
    else:
        row["value"] = value
    for k in ("ok", "error", "traceback", "wall_time"):
        row[k] = out[k]
    return _Record(row)


def _failure(exc: BaseException, where: str) -> dict[str, Any]:
    tb = "".join(_traceback.format_exception(type(exc), exc, exc.__traceback__))
    return {"ok": False, "value": None, "error": f"{type(exc).__name__}: {exc} ({where})",
            "traceback": tb, "wall_time": float("nan")}


def _is_dask(executor: Any) -> bool:
    """A ``distributed.Client`` or its ``ClientExecutor`` (their submit accepts ``pure``)."""
    mod = type(executor).__module__ or ""
    return mod.split(".")[0] == "distributed" and type(executor).__name__ in (
        "Client", "ClientExecutor")


def _executor_name(executor: Any) -> str:
    if executor is None:
        return "in-process"
    return f"{type(executor).__module__}.{type(executor).__qualname__}"


@dataclass(frozen=True)
class SweepResult:
    """The table returned by :func:`sweep`: one read-only record per grid point.

    Parameters
    ----------
    records : sequence of dict
        One row per grid point, in grid order. Each row holds the point's
        parameters, the returned value (the items of a returned ``dict`` as
        columns, any other value in column ``"value"``; a failed point has
        no value columns), ``"ok"`` (bool),
        ``"error"`` (``"Type: message"`` or ``None``), ``"traceback"`` (str or
        ``None``) and ``"wall_time"`` (seconds spent in ``design_fn``, measured
        where it ran).
    parameters : tuple of str
        The parameter names, in grid order of first appearance.
    wall_time : float
        Seconds for the whole sweep (submission to last result).
    executor : str
        ``"in-process"`` or the executor's class name.

    Raises
    ------
    InputError
        If ``records`` is not a sequence of mappings.

    Notes
    -----
    Built for the design studies of paper Sec. 5.2 (``tau``, ``W_e`` and the
    ``W_r0`` cut-off of eq. 9). The records are read-only ``dict`` subclasses;
    copy one with ``dict(record)`` to change it.
    """

    records: tuple[dict[str, Any], ...]
    parameters: tuple[str, ...] = field(default=())
    wall_time: float = float("nan")
    executor: str = "in-process"

    def __post_init__(self) -> None:
        recs = self.records
        if isinstance(recs, (str, bytes, Mapping)) or not isinstance(recs, Iterable):
            raise fail("records", "a sequence of dicts", type(recs).__name__)
        recs = tuple(recs)
        for i, r in enumerate(recs):
            if not isinstance(r, Mapping):
                raise fail(f"records[{i}]", "a dict", type(r).__name__)
        object.__setattr__(self, "records",
                           tuple(r if isinstance(r, _Record) else _Record(r) for r in recs))
        object.__setattr__(self, "parameters", tuple(str(p) for p in self.parameters))

    def __len__(self) -> int:
        return len(self.records)

    @property
    def columns(self) -> tuple[str, ...]:
        """All column names, parameters first, in order of first appearance."""
        seen: dict[str, None] = dict.fromkeys(self.parameters)
        for r in self.records:
            seen.update(dict.fromkeys(r))
        return tuple(seen)

    @property
    def failures(self) -> tuple[dict[str, Any], ...]:
        """The records whose ``design_fn`` call raised (``ok`` is False), in grid order."""
        return tuple(r for r in self.records if not r["ok"])

    @property
    def ok(self) -> bool:
        """True when every point succeeded."""
        return all(r["ok"] for r in self.records)

    def column(self, name: str) -> list[Any]:
        """The values of one column, in grid order (``None`` where a record lacks it).

        Parameters
        ----------
        name : str
            A column name, see :attr:`columns`.

        Returns
        -------
        list

        Raises
        ------
        InputError
            If no record has a column ``name``.
        """
        if name not in self.columns:
            raise fail("name", f"one of the columns {self.columns}", repr(name))
        return [r.get(name) for r in self.records]

    def to_dataframe(self) -> Any:
        """The records as a :class:`pandas.DataFrame` (one row per grid point, grid order).

        Returns
        -------
        pandas.DataFrame
            Columns as :attr:`columns`; the index is the grid position.

        Raises
        ------
        ImportError
            If pandas is not installed (with the install hint).
        """
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("SweepResult.to_dataframe needs pandas: pip install pandas "
                              "(or use .records / .column(name))") from exc
        return pd.DataFrame([dict(r) for r in self.records], columns=list(self.columns))


def sweep(design_fn: Callable[..., Any], grid: Any, *,
          executor: Executor | Any | None = None) -> SweepResult:
    """Run ``design_fn(**point)`` for every point of ``grid`` and tabulate the outcomes.

    The tool for the design studies of paper Sec. 5.2: explore the preview
    length ``tau``, the error weight ``W_e`` and the reference weight ``W_r0``
    of the generalized plant eq. (9) and compare the resulting ``gamma`` and
    spatial errors ``e_z``.

    Parameters
    ----------
    design_fn : callable
        Called as ``design_fn(**point)``. If it returns a ``dict``, its items
        become columns of the record (a key equal to a parameter name or to one
        of :data:`RESERVED_COLUMNS` is stored as ``"value.<key>"``); any other
        return value is stored in column ``"value"``. On an executor that runs
        in other processes it must be picklable (a module-level function or a
        :func:`functools.partial` of one).
    grid : list of dict or dict of lists
        Either an explicit list of points, each a dict ``{name: value}``, run in
        list order; or a dict ``{name: [values...]}`` meaning the Cartesian
        product of the lists, in :func:`itertools.product` order (the last key
        varies fastest). Parameter names must be identifiers and may not be one
        of :data:`RESERVED_COLUMNS`.
    executor : concurrent.futures.Executor, dask.distributed.Client or None
        Where to run the points. ``None`` (default) runs them one after the
        other in this process. Anything with ``submit(fn, *args)`` returning
        futures with ``.result()`` works: a
        :class:`~concurrent.futures.ThreadPoolExecutor` or
        :class:`~concurrent.futures.ProcessPoolExecutor`, a
        ``dask.distributed.Client`` or its ``get_executor()`` (submitted with
        ``pure=False``: equal points are still evaluated separately). The
        executor is not shut down.

    Returns
    -------
    SweepResult
        One record per point, in grid order, whatever order the points finished
        in. A point whose ``design_fn`` raised has ``ok=False``, its error as
        ``"Type: message"`` and the formatted traceback; so has a point the
        executor failed to run (e.g. ``design_fn`` not picklable, worker lost),
        with ``wall_time`` NaN. Failures never stop the other points.

    Raises
    ------
    InputError
        If ``design_fn`` is not callable, ``grid`` is empty or is neither a list
        of dicts nor a dict of non-empty lists, a parameter name is not an
        identifier or is reserved, or ``executor`` has no ``submit`` method.

    See Also
    --------
    SweepResult.to_dataframe : the table as a pandas DataFrame.

    Notes
    -----
    ``KeyboardInterrupt`` and other non-``Exception`` errors raised by
    ``design_fn`` in-process are not caught: they stop the sweep, as they should.
    """
    if not callable(design_fn):
        raise fail("design_fn", "a callable", type(design_fn).__name__)
    points = _expand_grid(grid)
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise fail("executor", "None, a concurrent.futures.Executor or a dask Client "
                   "(an object with submit())", type(executor).__name__)
    params: dict[str, None] = {}
    for p in points:
        params.update(dict.fromkeys(p))
    t0 = time.perf_counter()
    outs: list[dict[str, Any]] = []
    if executor is None:
        outs = [_run_point(design_fn, p) for p in points]
    else:
        futures: list[Any] = []
        # dask would merge identical (function, arguments) into one task by default
        # ("pure"); every grid point is its own evaluation here
        extra = {"pure": False} if _is_dask(executor) else {}
        for p in points:
            try:
                futures.append(executor.submit(_run_point, design_fn, p, **extra))
            except Exception as exc:  # noqa: BLE001 - a point the executor refused is recorded
                futures.append(_failure(exc, "executor.submit failed"))
        for fut in futures:
            if isinstance(fut, dict):
                outs.append(fut)
                continue
            try:
                outs.append(fut.result())
            except (Exception, CancelledError) as exc:  # noqa: BLE001 - lost points are recorded
                outs.append(_failure(exc, "the executor could not run this point"))
    records = tuple(_make_record(p, o) for p, o in zip(points, outs, strict=True))
    return SweepResult(records, parameters=tuple(params), wall_time=time.perf_counter() - t0,
                       executor=_executor_name(executor))
