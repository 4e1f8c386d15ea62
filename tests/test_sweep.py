"""`spatial_hinf.sweep`: design studies in-process, on threads and on a dask cluster (issue 8)."""

from __future__ import annotations

import math
import pickle
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from spatial_hinf import FreeFreePlate, InputError
from spatial_hinf.sweep import RESERVED_COLUMNS, SweepResult, sweep


def plate_modes(thickness: float, lx: float) -> dict[str, float]:
    """First three flexible modes of a free-free aluminium plate (paper eq. 1, Ritz).

    A real, small computation of the library: a 64-function Rayleigh-Ritz model
    (``order=8``) of a ``lx x 0.36 m`` plate, the wafer stage's geometry family.
    """
    p = FreeFreePlate(lx, 0.36, thickness, E=70e9, nu=0.33, density=2700.0, order=8)
    f = p.omega(6)[3:] / (2 * np.pi)
    return {"f1_hz": float(f[0]), "f2_hz": float(f[1]), "f3_hz": float(f[2]),
            "mass_kg": p.mass}


def first_mode_or_fail(thickness: float) -> float:
    """Non-dict result; raises for an invalid thickness (the plate validates it)."""
    return float(FreeFreePlate(0.46, 0.36, thickness, E=70e9, nu=0.33, density=2700.0,
                               order=8).omega(4)[3])


#: 10 thicknesses x 5 lengths = 50 design points.
GRID = {"thickness": list(np.linspace(0.015, 0.035, 10)), "lx": [0.36, 0.40, 0.44, 0.46, 0.50]}


def _values(res: SweepResult) -> np.ndarray:
    return np.array([[r["thickness"], r["lx"], r["f1_hz"], r["f2_hz"], r["f3_hz"]]
                     for r in res.records])


@pytest.fixture(scope="module")
def reference() -> SweepResult:
    return sweep(plate_modes, GRID)


def test_in_process_default(reference):
    res = reference
    assert len(res) == 50 and res.ok and res.failures == ()
    assert res.executor == "in-process"
    assert res.parameters == ("thickness", "lx")
    # grid order = itertools.product order (last key fastest)
    assert [r["lx"] for r in res.records[:5]] == GRID["lx"]
    assert res.records[5]["thickness"] == GRID["thickness"][1]
    # physics: bending frequencies scale linearly with the thickness (Kirchhoff plate,
    # omega ~ h for fixed lateral size) -- exact for this Ritz model
    t = np.array(res.column("thickness"))
    f1 = np.array(res.column("f1_hz"))
    same_lx = np.array(res.column("lx")) == 0.46
    np.testing.assert_allclose(f1[same_lx] / t[same_lx], (f1[same_lx] / t[same_lx])[0], rtol=1e-9)
    assert all(r["wall_time"] >= 0 and r["error"] is None and r["traceback"] is None
               for r in res.records)
    assert set(RESERVED_COLUMNS) - {"value"} <= set(res.columns)


def test_thread_pool_matches(reference):
    with ThreadPoolExecutor(max_workers=3) as pool:
        res = sweep(plate_modes, GRID, executor=pool)
    assert res.ok and "ThreadPoolExecutor" in res.executor
    np.testing.assert_allclose(_values(res), _values(reference), rtol=1e-12)


@pytest.mark.slow  # known: worker results differed by ~4e-5 relative once (issue 8 notes);
# not reproduced since (bitwise equal, any BLAS thread count); the test now first checks
# that the workers import the same spatial_hinf as this process
def test_dask_local_cluster_matches(reference):
    distributed = pytest.importorskip("distributed")
    cloudpickle = pytest.importorskip("cloudpickle")
    # worker processes cannot import this test module: ship its functions by value
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None, silence_logs=40) as cluster, \
                distributed.Client(cluster) as client:
            # the workers must run the same code as this process (a worker that imports
            # another copy of spatial_hinf gives silently different numbers)
            where = client.run(_package_file)
            assert set(where.values()) == {_package_file()}, (
                f"dask workers import spatial_hinf from {sorted(set(where.values()))}, "
                f"this process from {_package_file()}")
            grid = [dict(p) for p in _points(GRID)]
            grid.insert(17, {"thickness": -0.01, "lx": 0.46})  # one bad point
            res_client = sweep(plate_modes, grid, executor=client)
            res_exec = sweep(plate_modes, GRID, executor=client.get_executor())
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert len(res_client) == 51 and len(res_client.failures) == 1
    bad = res_client.records[17]
    assert bad["ok"] is False and bad["thickness"] == -0.01
    assert bad["error"].startswith("InputError: thickness: expected a finite positive")
    assert "Traceback" in bad["traceback"] and "plate.py" in bad["traceback"]
    good = SweepResult(res_client.records[:17] + res_client.records[18:])
    np.testing.assert_allclose(_values(good), _values(reference), rtol=1e-12)
    assert res_exec.ok
    np.testing.assert_allclose(_values(res_exec), _values(reference), rtol=1e-12)


def random_draw(x: int) -> float:
    """An impure design function: equal points must still be evaluated separately."""
    return float(np.random.default_rng().random())


def test_dask_in_process_cluster_matches(reference):
    """>= 50 points on a LocalCluster with thread workers (no process start-up, default run)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None, silence_logs=40) as cluster, \
            distributed.Client(cluster) as client:
        grid = [dict(p) for p in _points(GRID)]
        grid.insert(3, {"thickness": 0.0, "lx": 0.46})  # one bad point
        res = sweep(plate_modes, grid, executor=client)
        twice = sweep(random_draw, [{"x": 1}, {"x": 1}], executor=client)
    assert "Client" in res.executor and len(res) == 51
    assert [r["ok"] for r in res.records].count(False) == 1 and not res.records[3]["ok"]
    assert res.records[3]["error"].startswith("InputError: thickness")
    good = SweepResult(res.records[:3] + res.records[4:])
    np.testing.assert_allclose(_values(good), _values(reference), rtol=1e-12)
    # submitted with pure=False: two evaluations, not one shared task
    assert twice.ok and twice.records[0]["value"] != twice.records[1]["value"]


def _package_file() -> str:
    import spatial_hinf

    return str(spatial_hinf.__file__)


def _points(grid):
    import itertools

    keys = list(grid)
    return [dict(zip(keys, c, strict=True)) for c in itertools.product(*grid.values())]


def test_failing_point_recorded_others_complete():
    res = sweep(first_mode_or_fail, [{"thickness": 0.02}, {"thickness": float("nan")},
                                     {"thickness": 0.025}])
    assert [r["ok"] for r in res.records] == [True, False, True]
    assert len(res.failures) == 1 and not res.ok
    f = res.failures[0]
    assert f["error"].startswith("InputError: thickness")
    assert "Traceback (most recent call last)" in f["traceback"]
    assert "value" not in f and res.column("value")[1] is None
    # non-dict return values land in the "value" column
    assert 2 * math.pi * 300 < res.records[0]["value"] < res.records[2]["value"]
    df = res.to_dataframe()
    assert list(df["ok"]) == [True, False, True] and df.shape[0] == 3


def test_unpicklable_function_is_recorded_not_lost():
    from concurrent.futures import ProcessPoolExecutor

    offset = 1.0

    def local(x):  # a closure: cannot be pickled for another process
        return x + offset

    with ProcessPoolExecutor(max_workers=1) as pool:
        res = sweep(local, {"x": [1, 2]}, executor=pool)
    assert len(res) == 2 and len(res.failures) == 2
    assert all("could not run" in r["error"] or "submit" in r["error"] for r in res.failures)
    assert all(math.isnan(r["wall_time"]) for r in res.failures)


def test_dict_result_collisions_and_readonly():
    res = sweep(lambda a: {"a": 2 * a, "ok": "x", "b": 1}, [{"a": 1}])
    r = res.records[0]
    assert r["a"] == 1 and r["value.a"] == 2 and r["value.ok"] == "x" and r["ok"] is True
    with pytest.raises(TypeError, match="read-only"):
        r["a"] = 5
    assert pickle.loads(pickle.dumps(res)).records == res.records
    with pytest.raises(InputError, match="name: expected one of the columns"):
        res.column("nope")


@pytest.mark.parametrize(("grid", "match"), [
    ([], "grid: expected a non-empty list"),
    ({}, "grid: expected a non-empty dict"),
    ({"tau": []}, r"grid\['tau'\]: expected at least one value"),
    ({"tau": 5}, r"grid\['tau'\]: expected a list of values"),
    ({"tau": "abc"}, r"grid\['tau'\]: expected a list of values"),
    ([{"tau": 1}, 3], r"grid\[1\]: expected a dict"),
    ([{"not valid": 1}], r"grid\[0\]: expected parameter names that are valid identifiers"),
    ({1: [1]}, "grid: expected parameter names that are valid identifiers"),
    ([{"ok": 1}], r"grid\[0\]: expected parameter names other than"),
    ("tau", "grid: expected a list of dicts or a dict of lists"),
    (42, "grid: expected a list of dicts or a dict of lists"),
])
def test_grid_validation(grid, match):
    with pytest.raises(InputError, match=match):
        sweep(first_mode_or_fail, grid)


def test_argument_validation():
    with pytest.raises(InputError, match="design_fn: expected a callable"):
        sweep(42, {"thickness": [0.02]})
    with pytest.raises(InputError, match="executor: expected None, a concurrent"):
        sweep(first_mode_or_fail, {"thickness": [0.02]}, executor=object())
    with pytest.raises(InputError, match=r"records\[0\]: expected a dict"):
        SweepResult([1])
    with pytest.raises(InputError, match="records: expected a sequence of dicts"):
        SweepResult(5)


def test_to_dataframe_without_pandas(monkeypatch):
    res = sweep(first_mode_or_fail, {"thickness": [0.02]})
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas -> ImportError
    with pytest.raises(ImportError, match="needs pandas: pip install pandas"):
        res.to_dataframe()
    assert res.column("thickness") == [0.02]  # the table is still usable without pandas
