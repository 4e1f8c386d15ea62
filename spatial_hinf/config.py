"""The study on your own stage, from a TOML configuration (``spatial-hinf study CONFIG.toml``).

The configuration names the plate, the region of interest, the data (an FRF file in any
format :func:`spatial_hinf.read_frf` reads, time records for
:func:`spatial_hinf.estimate_frf`, or a simulated measurement of the benchmark), the
identification and control layouts, the design settings, the trajectory and the model
the closed loop is simulated on. ``spatial-hinf demo --write-config FILE`` writes the
benchmark's own configuration (paper Sec. 5), a working start. Every table and key::

    [stage]           lx, ly (plate [0, lx] x [0, ly] in m); for truth = "benchmark" or
                      source = "benchmark" also thickness, E, nu, density, n_truth_flex
    [region]          shape = "disc" (center, radius) | "rectangle" (x0, y0, x1, y1)
                      | "polygon" (vertices): the region D of the spatial norm (eq. 6)
    [data]            source = "frf": file, format, response, scale, geometry
                        ([[node, x, y], ...]), outputs, inputs (node numbers)
                      source = "time": files (.npz or .mat, arrays u and y), fs,
                        nperseg, noverlap, window, hold, freq_range
                      source = "benchmark": noise, seed, n_lines
    [identification]  sensor_xy, actuator_xy (where the data have no coordinates, or
                      the benchmark layout to measure), n_flex, n_rigid, weights,
                      freq_range
    [control]         actuator_xy (identification actuators used for control),
                      sensor_xy (4 local sensors among the identification sensors),
                      tau, Ts, method, ref_modes
    [trajectory]      stroke, velocity, acceleration, jerk, snap, t_start, duration;
                      poi_center, poi_radius, period, amplitude (the point of interest)
    [truth]           model = "benchmark" (the plate of [stage], all its modes) or
                      "identified" (the identified model and completed shapes)
    [output]          dir, controller (file stem of the .npz/.mat/.json controller)

Relative paths are relative to the configuration file. Unknown tables or keys, and
values of the wrong kind, are refused naming the key.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._files import READ_ERRORS, atomic_write, output_path
from ._validate import fail
from .errors import InputError
from .wafer_stage import WaferStage

__all__ = ["StudyConfig", "load_config", "run_config", "write_benchmark_config"]

_SCHEMA: dict[str, dict[str, str]] = {
    "stage": {"lx": "pos", "ly": "pos", "thickness": "pos", "E": "pos", "nu": "num",
              "density": "pos", "n_truth_flex": "int"},
    "region": {"shape": "str", "center": "xy", "radius": "pos", "x0": "num", "y0": "num",
               "x1": "num", "y1": "num", "vertices": "points"},
    "data": {"source": "str", "file": "str", "format": "str", "response": "str",
             "scale": "num", "geometry": "table", "outputs": "ints", "inputs": "ints",
             "files": "strs", "fs": "pos", "nperseg": "int", "noverlap": "int",
             "window": "str", "hold": "str", "freq_range": "pair", "noise": "nonneg",
             "seed": "int", "n_lines": "int"},
    "identification": {"sensor_xy": "points", "actuator_xy": "points", "n_flex": "int",
                       "n_rigid": "int", "weights": "str", "freq_range": "pair"},
    "control": {"actuator_xy": "points", "sensor_xy": "points", "tau": "int", "Ts": "pos",
                "method": "str", "ref_modes": "ints"},
    "trajectory": {"stroke": "num", "velocity": "pos", "acceleration": "pos", "jerk": "pos",
                   "snap": "pos", "t_start": "nonneg", "duration": "pos", "poi_center": "xy",
                   "poi_radius": "pos", "period": "pos", "amplitude": "pos"},
    "truth": {"model": "str"},
    "output": {"dir": "str", "controller": "str"},
}
_KINDS = {"pos": "a positive number", "num": "a number", "nonneg": "a non-negative number",
          "int": "an integer", "str": "a string", "xy": "a point [x, y] in m",
          "points": "a list of points [[x, y], ...] in m", "ints": "a list of integers",
          "strs": "a list of strings", "pair": "a pair [low, high]",
          "table": "rows [node, x, y]"}
_CHOICES = {("region", "shape"): ("disc", "rectangle", "polygon"),
            ("data", "source"): ("frf", "time", "benchmark"),
            ("truth", "model"): ("benchmark", "identified"),
            ("identification", "weights"): ("relative", "variance", "none"),
            ("control", "method"): ("fast", "lmi", "riccati")}
#: Local sensors of the study's feedback loop (:func:`spatial_hinf.simulation.simulate`).
N_LOCAL = 4


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_value(name: str, kind: str, v: Any) -> Any:
    ok = {
        "pos": lambda: _num(v) and v > 0, "num": lambda: _num(v),
        "nonneg": lambda: _num(v) and v >= 0,
        "int": lambda: isinstance(v, int) and not isinstance(v, bool),
        "str": lambda: isinstance(v, str) and v != "",
        "xy": lambda: isinstance(v, list) and len(v) == 2 and all(map(_num, v)),
        "points": lambda: (isinstance(v, list) and len(v) > 0
                           and all(isinstance(p, list) and len(p) == 2 and all(map(_num, p))
                                   for p in v)),
        "ints": lambda: (isinstance(v, list) and len(v) > 0
                         and all(isinstance(i, int) and not isinstance(i, bool) for i in v)),
        "strs": lambda: (isinstance(v, list) and len(v) > 0
                         and all(isinstance(s, str) and s for s in v)),
        "pair": lambda: isinstance(v, list) and len(v) == 2 and all(map(_num, v)) and v[0] < v[1],
        "table": lambda: (isinstance(v, list) and len(v) > 0
                          and all(isinstance(r, list) and len(r) == 3 and all(map(_num, r))
                                  for r in v)),
    }[kind]()
    if not ok:
        raise fail(name, _KINDS[kind], repr(v))
    return v


@dataclass(frozen=True)
class StudyConfig:
    """A validated study configuration (the tables of the module docstring).

    Attributes
    ----------
    tables : dict
        ``{table: {key: value}}`` as read, every key checked against the schema.
    base : pathlib.Path
        Directory relative paths are taken from.
    source : str
        Where the configuration came from (for messages).
    """

    tables: dict = field(repr=False)
    base: Path = Path(".")
    source: str = "<config>"

    def get(self, table: str, key: str, default: Any = None) -> Any:
        """A value, or ``default`` when the key is absent."""
        return self.tables.get(table, {}).get(key, default)

    def name(self, table: str, key: str) -> str:
        """How messages name a key: ``FILE: [table] key``."""
        return f"{self.source}: [{table}] {key}"

    def require(self, table: str, key: str) -> Any:
        """A value that must be present."""
        v = self.get(table, key)
        if v is None:
            raise fail(self.name(table, key), _KINDS[_SCHEMA[table][key]], "no such key")
        return v

    def path(self, value: str) -> Path:
        """A path from the configuration, relative to its file."""
        p = Path(value)
        return p if p.is_absolute() else self.base / p

    @property
    def out(self) -> str:
        """The output directory (``[output] dir``, default ``study_out``)."""
        return str(self.path(self.get("output", "dir", "study_out")))


def _parse(tables: Any, source: str, base: Path) -> StudyConfig:
    if not isinstance(tables, dict):  # pragma: no cover - TOML documents are tables
        raise fail(source, "a TOML document of tables", type(tables).__name__)
    for t, keys in tables.items():
        if t not in _SCHEMA:
            raise fail(f"{source}: [{t}]", "one of the tables " + ", ".join(_SCHEMA), "unknown")
        if not isinstance(keys, dict):
            raise fail(f"{source}: {t}", "a table [" + t + "]", repr(keys))
        for k, v in keys.items():
            if k not in _SCHEMA[t]:
                raise fail(f"{source}: [{t}] {k}", "one of the keys " + ", ".join(_SCHEMA[t]),
                           "unknown")
            _check_value(f"{source}: [{t}] {k}", _SCHEMA[t][k], v)
            allowed = _CHOICES.get((t, k))
            if allowed and v not in allowed:
                raise fail(f"{source}: [{t}] {k}", "one of " + ", ".join(map(repr, allowed)),
                           repr(v))
    cfg = StudyConfig(tables, base, source)
    for t, k in (("stage", "lx"), ("stage", "ly"), ("region", "shape"), ("data", "source"),
                 ("identification", "n_flex"), ("control", "actuator_xy"),
                 ("control", "sensor_xy")):
        cfg.require(t, k)
    return cfg


def _toml_loads(text: str) -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    return tomllib.loads(text)


def load_config(path: str | os.PathLike) -> StudyConfig:
    """Read and validate a study configuration (TOML, the module docstring's tables).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    StudyConfig

    Raises
    ------
    InputError
        If the file is missing or not TOML, or a table, key or value is wrong (the
        message names the file, table and key).
    """
    if not isinstance(path, (str, os.PathLike)) or str(path).strip() == "":
        raise fail("config", "a file name", repr(path))
    p = Path(path)
    if not p.is_file():
        raise fail("config", "an existing TOML file", f"no file {str(p)!r}")
    try:
        tables = _toml_loads(p.read_text())
    except READ_ERRORS as exc:  # TOMLDecodeError is a ValueError
        raise fail("config", "a TOML file", f"{str(p)!r}, which cannot be read ({exc})"
                   ) from None
    return _parse(tables, str(p), p.parent)


# ----------------------------------------------------------------- the configured stage
def _tuple_points(a: Any) -> tuple | None:
    return None if a is None else tuple(tuple(float(c) for c in p) for p in np.asarray(a))


@dataclass(frozen=True)
class ConfiguredStage(WaferStage):
    """The benchmark plate (:class:`WaferStage`) with a configured layout and region.

    Every layout left ``None`` is the benchmark's own; ``region`` replaces the wafer
    disc as the region of interest.
    """

    ident_sensors: tuple | None = None
    ident_actuators: tuple | None = None
    local_sensors: tuple | None = None
    local_actuators: tuple | None = None
    region: Any = None

    @property
    def ident_sensor_xy(self) -> np.ndarray:  # noqa: D102 - as WaferStage
        return super().ident_sensor_xy if self.ident_sensors is None \
            else np.array(self.ident_sensors)

    @property
    def ident_actuator_xy(self) -> np.ndarray:  # noqa: D102
        return super().ident_actuator_xy if self.ident_actuators is None \
            else np.array(self.ident_actuators)

    @property
    def local_sensor_xy(self) -> np.ndarray:  # noqa: D102
        return super().local_sensor_xy if self.local_sensors is None \
            else np.array(self.local_sensors)

    @property
    def local_actuator_xy(self) -> np.ndarray:  # noqa: D102
        return super().local_actuator_xy if self.local_actuators is None \
            else np.array(self.local_actuators)

    @property
    def wafer(self):  # noqa: D102
        return super().wafer if self.region is None else self.region


@dataclass(frozen=True)
class IdentifiedTruth:
    """The identified model as the simulated plant (a measured stage has no other truth).

    Offers what :func:`spatial_hinf.simulation.simulate` and ``physical_floor`` use of a
    stage: its layouts, region, centre, model on a layout and mode shapes.
    """

    model: Any
    shapes: Any
    local_sensor_xy: np.ndarray
    local_actuator_xy: np.ndarray
    wafer: Any
    center: np.ndarray

    def truth_model(self, sensor_xy: Any = None, actuator_xy: Any = None,
                    n_modes: int | None = None) -> Any:
        """The identified model on a layout of identified sensors and actuators."""
        out = _match("sensor_xy", sensor_xy, self.model.sensor_xy)
        inp = _match("actuator_xy", actuator_xy, self.model.actuator_xy)
        return self.model.select(inputs=inp, outputs=out)

    def truth_shapes(self, xy: Any, n_modes: int | None = None) -> np.ndarray:
        """The completed shapes ``L(rho)`` (eq. 3)."""
        L = self.shapes(xy)
        return L if n_modes is None else L[:, :n_modes]


def _match(name: str, xy: Any, among: np.ndarray | None, tol: float = 1e-9) -> list[int]:
    """Indices of the points ``xy`` among ``among`` (coordinates equal to ``tol`` m)."""
    if among is None:
        raise fail(name, "coordinates of the identification layout", "data without them")
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    d = np.linalg.norm(pts[:, None, :] - np.asarray(among)[None, :, :], axis=2)
    idx = d.argmin(axis=1)
    far = np.flatnonzero(d[np.arange(len(pts)), idx] > tol)
    if far.size:
        raise fail(name, "points of the identification layout (control sensors and "
                   "actuators must have been identified)", f"{pts[far].tolist()} not among them")
    return idx.tolist()


def _region(cfg: StudyConfig) -> Any:
    from .spatial import Disc, Polygon, Rectangle

    shape = cfg.require("region", "shape")
    try:
        if shape == "disc":
            return Disc(tuple(cfg.require("region", "center")), cfg.require("region", "radius"))
        if shape == "rectangle":
            return Rectangle(*(cfg.require("region", k) for k in ("x0", "y0", "x1", "y1")))
        return Polygon(np.array(cfg.require("region", "vertices"), dtype=float))
    except InputError as exc:
        raise fail(cfg.name("region", shape), f"a valid {shape}", str(exc)) from None


def _stage(cfg: StudyConfig, region: Any) -> ConfiguredStage:
    kw = {k: cfg.get("stage", k) for k in _SCHEMA["stage"] if cfg.get("stage", k) is not None}
    poi_c, poi_r = _poi(cfg, region)
    try:
        return ConfiguredStage(**kw, wafer_center=poi_c, wafer_radius=poi_r,
                               ident_sensors=_tuple_points(cfg.get("identification",
                                                                   "sensor_xy")),
                               ident_actuators=_tuple_points(cfg.get("identification",
                                                                     "actuator_xy")),
                               local_sensors=_tuple_points(cfg.get("control", "sensor_xy")),
                               local_actuators=_tuple_points(cfg.get("control",
                                                                     "actuator_xy")),
                               region=region)
    except InputError as exc:
        raise fail(cfg.name("stage", "lx"), "a plate that holds the region and point of "
                   "interest", str(exc)) from None


def _poi(cfg: StudyConfig, region: Any) -> tuple[tuple[float, float], float]:
    """Centre and radius of the point of interest's sweep (default: the region's)."""
    x0, y0, x1, y1 = region.bounds()
    c = cfg.get("trajectory", "poi_center")
    r = cfg.get("trajectory", "poi_radius")
    if c is None:
        c = list(region.center) if hasattr(region, "radius") else [0.5 * (x0 + x1),
                                                                    0.5 * (y0 + y1)]
    if r is None:
        r = region.radius if hasattr(region, "radius") else 0.5 * min(x1 - x0, y1 - y0)
    return (float(c[0]), float(c[1])), float(r)


# ------------------------------------------------------------------------------ data
def _frf(cfg: StudyConfig, stage: ConfiguredStage, progress: Callable[[str], None]) -> Any:
    from .modal import FrequencyResponse

    src = cfg.require("data", "source")
    if src == "benchmark":
        noise, seed = cfg.get("data", "noise", 0.01), cfg.get("data", "seed", 0)
        progress(f"1/6 measuring the FRF of the identification layout (noise {noise:g}, "
                 f"seed {seed})")
        n_lines = cfg.get("data", "n_lines")
        freq = None if n_lines is None else stage.default_freq(n_lines)
        return stage.measure_frf(freq, noise=noise, seed=seed)
    s_xy, a_xy = cfg.get("identification", "sensor_xy"), cfg.get("identification",
                                                                  "actuator_xy")
    if src == "frf":
        from .io import read_frf

        f = cfg.path(cfg.require("data", "file"))
        progress(f"1/6 reading the FRF from {f}")
        kw = {k: cfg.get("data", k) for k in ("format", "response", "outputs", "inputs")}
        frf = read_frf(f, geometry=cfg.get("data", "geometry"),
                       scale=cfg.get("data", "scale", 1.0), **kw)
    else:
        frf = _estimate(cfg, progress)
    if frf.output_xy is None or frf.input_xy is None:
        if s_xy is None or a_xy is None:
            raise fail(cfg.name("identification", "sensor_xy"),
                       "sensor_xy and actuator_xy (the data have no coordinates)", "none")
        for key, xy, n in (("sensor_xy", s_xy, frf.n_outputs), ("actuator_xy", a_xy,
                                                                 frf.n_inputs)):
            if len(xy) != n:
                raise fail(cfg.name("identification", key), f"{n} points, one per channel of "
                           "the data", f"{len(xy)} points")
        frf = FrequencyResponse(frf.freq, frf.H, output_xy=s_xy, input_xy=a_xy,
                                variance=frf.variance)
    return frf


def _estimate(cfg: StudyConfig, progress: Callable[[str], None]) -> Any:
    import scipy.io

    from .estimate import estimate_frf

    us, ys = [], []
    for name in cfg.require("data", "files"):
        p = cfg.path(name)
        try:
            d = (dict(np.load(p, allow_pickle=False)) if p.suffix == ".npz"
                 else scipy.io.loadmat(p))
        except (FileNotFoundError, *READ_ERRORS) as exc:
            raise fail(cfg.name("data", "files"), "time-record files (.npz or .mat with "
                       "arrays u and y)", f"{str(p)!r}, which cannot be read ({exc})") from None
        if "u" not in d or "y" not in d:
            raise fail(cfg.name("data", "files"), "files with arrays u (forces) and y "
                       "(sensors)", f"{str(p)!r} with {sorted(k for k in d if k[0] != '_')}")
        us.append(np.asarray(d["u"], dtype=float))
        ys.append(np.asarray(d["y"], dtype=float))
    progress(f"1/6 estimating the FRF from {len(us)} time record(s) (H1, Welch)")
    kw = {k: cfg.get("data", k) for k in ("nperseg", "noverlap", "window", "hold",
                                          "freq_range") if cfg.get("data", k) is not None}
    return estimate_frf(us, ys, cfg.require("data", "fs"), **kw)


# ------------------------------------------------------------------------------- run
def run_config(cfg: StudyConfig, *, out: Any = None, json_metrics: bool = True,
               progress: Callable[[str], None] = print, figures: bool = True
               ) -> dict[str, Any]:
    """Run the study a configuration describes (the pipeline of paper Sec. 5).

    The same steps as :func:`spatial_hinf.simulation.run_study` (on the benchmark's
    configuration the same numbers): FRF, :func:`~spatial_hinf.fit_modal` (step I1),
    :func:`~spatial_hinf.complete_shapes` (I2) over the plate, global (eq. 9) and local
    designs, closed-loop simulations with 100 Hz feedback on the configured truth,
    metrics, report, figures and the global controller (``.npz``, ``.mat``, ``.json``).

    Parameters
    ----------
    cfg : StudyConfig
        From :func:`load_config`.
    out : path-like, optional
        Output directory (default: none written).
    json_metrics : bool
        Write ``metrics.json``.
    progress : callable
        Receives one line per step.
    figures : bool
        Draw the figures (needs matplotlib).

    Returns
    -------
    dict
        The metrics (the keys of ``run_study``'s).

    Raises
    ------
    InputError
        On configuration values the steps refuse (named by key where they come from one).
    """
    from .feedforward import design_global_feedforward, design_local_feedforward
    from .identification import fit_modal
    from .shapes import complete_shapes
    from .simulation import (
        feedback_controller,
        layout_beyond,
        local_predictor,
        physical_floor,
        point_of_interest,
        point_to_point,
        simulate,
        write_report,
    )
    from .spatial import Rectangle

    if not isinstance(cfg, StudyConfig):
        raise fail("cfg", "a StudyConfig (from load_config)", type(cfg).__name__)
    t0 = time.perf_counter()
    region = _region(cfg)
    stage = _stage(cfg, region)
    if len(cfg.require("control", "sensor_xy")) != N_LOCAL:
        raise fail(cfg.name("control", "sensor_xy"), f"{N_LOCAL} local sensors (the feedback "
                   "loop of the study)", f"{len(cfg.get('control', 'sensor_xy'))} points")
    frf = _frf(cfg, stage, progress)
    act = _match(cfg.name("control", "actuator_xy"), cfg.require("control", "actuator_xy"),
                 frf.input_xy)
    sen = _match(cfg.name("control", "sensor_xy"), cfg.require("control", "sensor_xy"),
                 frf.output_xy)
    progress("2/6 identifying the modal model (structured least squares, step I1)")
    fit = fit_modal(frf, n_flex=cfg.require("identification", "n_flex"),
                    n_rigid=cfg.get("identification", "n_rigid", 3),
                    weights=cfg.get("identification", "weights", "relative"),
                    freq_range=cfg.get("identification", "freq_range"))
    model = fit.model.select(inputs=act)
    progress("3/6 completing the mode shapes over the stage (step I2)")
    shapes = complete_shapes(fit.model, domain=Rectangle(0.0, 0.0, stage.lx, stage.ly))
    progress("4/6 designing the global preview H-infinity feedforward (eq. 9)")
    kw = {"tau": cfg.get("control", "tau", 5), "Ts": cfg.get("control", "Ts", 1e-4),
          "method": cfg.get("control", "method", "fast"),
          "ref_modes": tuple(cfg.get("control", "ref_modes", [0]))}
    glob = design_global_feedforward(model, shapes, region, **kw)
    loc = design_local_feedforward(model, stage.local_sensor_xy, **kw)
    truth = stage if cfg.get("truth", "model", "benchmark") == "benchmark" else IdentifiedTruth(
        fit.model, shapes, stage.local_sensor_xy, stage.local_actuator_xy, region,
        stage.center)
    progress(f"5/6 simulating both on the {cfg.get('truth', 'model', 'benchmark')} truth "
             "with 100 Hz feedback")
    traj = {k: cfg.get("trajectory", k) for k in ("stroke", "velocity", "acceleration",
                                                   "jerk", "snap", "t_start", "duration")
            if cfg.get("trajectory", k) is not None}
    ref = point_to_point(Ts=glob.Ts, **traj)
    poi = {k: cfg.get("trajectory", k) for k in ("period", "amplitude")
           if cfg.get("trajectory", k) is not None}
    rho = point_of_interest(ref.t, stage.wafer_center, stage.wafer_radius, wafer=region,
                            **poi)
    fb = feedback_controller(model, stage.local_sensor_xy, glob.Ts)
    pred = local_predictor(fit, glob.Ts, outputs=sen, inputs=act)
    sims = {name: simulate(d, truth, ref, rho, feedback=fb, predictor=pred)
            for name, d in (("global", glob), ("local", loc))}
    st = None
    if truth is stage:
        # a plate truth: also the trajectory-aware design and the limits of the layout
        lay = {"inputs": act, "outputs": sen,
               "actuator_xy": np.asarray(stage.local_actuator_xy, dtype=float),
               "sensor_xy": np.asarray(stage.local_sensor_xy, dtype=float)}
        kw_sim = {"feedback": fb, "predictor": pred, "actuator_xy": lay["actuator_xy"],
                  "sensor_xy": lay["sensor_xy"]}
        st = layout_beyond(stage, fit, shapes, ref, rho, lay, kw_sim,
                           {"global": glob, "local": loc, "sims": sims}, progress)
    floor = physical_floor(truth, ref, rho)
    metrics = _metrics(sims, floor, glob, fit, truth, cfg, st)
    metrics["wall_time_s"] = time.perf_counter() - t0
    if out is not None:
        outdir = Path(out)
        outdir.mkdir(parents=True, exist_ok=True)
        progress(f"6/6 writing the controller, figures, report and metrics to {outdir}")
        stem = cfg.get("output", "controller", "controller")
        glob.save(outdir / f"{stem}.npz")
        glob.export(outdir / f"{stem}.mat")
        glob.export(outdir / f"{stem}.json")
        if figures:
            _figures(outdir, frf, fit, shapes, stage, sims, floor, progress)
        write_report(outdir / "report.md", metrics, fit, glob)
        src = cfg.get("data", "source")
        what = {"benchmark": "a simulated measurement of the benchmark plate",
                "frf": f"the FRF file {cfg.get('data', 'file')}",
                "time": f"time records {cfg.get('data', 'files')}"}[src]
        head = (f"Configuration {cfg.source}: data from {what} ({frf.n_outputs} sensors x "
                f"{frf.n_inputs} actuators, {frf.freq.size} lines), simulated on the "
                f"{cfg.get('truth', 'model', 'benchmark')} truth; controller "
                f"{stem}.npz / .mat / .json.\n\n")
        rep = outdir / "report.md"
        rep.write_text(head + rep.read_text())
        if json_metrics:
            (outdir / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _metrics(sims: dict, floor: dict, glob: Any, fit: Any, truth: Any,
             cfg: StudyConfig, st: dict | None = None) -> dict[str, Any]:
    """The metrics of :func:`spatial_hinf.simulation.run_study`, key for key (with the
    trajectory-aware design and the limits when the layout's study ``st`` has them)."""
    nr = truth.truth_model(sensor_xy=truth.local_sensor_xy,
                           actuator_xy=truth.local_actuator_xy).n_rigid
    nf = min(int(cfg.require("identification", "n_flex")), sims["global"].mode_contrib.shape[1]
             - nr)
    g, lo = sims["global"].metrics, sims["local"].metrics
    if st is not None:
        from .simulation import layout_metrics

        m: dict[str, Any] = layout_metrics(st)
    else:
        m = {name: {k: s.metrics[k] for k in ("peak_ez", "rms_ez", "peak_local", "rms_wafer")}
             for name, s in sims.items()}
    m["ratio_peak_ez"] = g["peak_ez"] / lo["peak_ez"]
    m["ratio_rms_wafer"] = g["rms_wafer"] / lo["rms_wafer"]
    m["quasi_static_peak_ez"] = floor["peak_ez"]
    m["quasi_static_ratio"] = floor["peak_ez"] / lo["peak_ez"]
    m["gamma_global"] = glob.gamma
    m["dc_error_global"] = glob.dc_error
    m["identification_error"] = float(fit.error)
    m["error_budget_peak_m"] = {name: {f"mode_{i + 1}": float(np.max(np.abs(
        s.mode_contrib[:, i]))) for i in range(nr, nr + nf)} for name, s in sims.items()}
    bench = cfg.get("data", "source") == "benchmark"
    m["seed"] = cfg.get("data", "seed", 0) if bench else None
    m["noise"] = cfg.get("data", "noise", 0.01) if bench else float("nan")
    if st is not None:
        m["actuators"] = len(st["layout"]["inputs"])
    return m


def _figures(outdir: Path, frf: Any, fit: Any, shapes: Any, stage: Any, sims: dict,
             floor: dict, progress: Callable[[str], None]) -> None:
    """The study's figures (paper Figs. 8-12) for any layout and region."""
    try:
        from .plotting import COLORS, require_matplotlib
        from .simulation import figure_reference

        plt = require_matplotlib()
    except ImportError:
        progress("matplotlib is not installed: no figures (pip install 'spatial-hinf[plot]')")
        return
    H = fit.model.frf(frf.freq)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for o, i in {(0, 0), (frf.n_outputs // 2, frf.n_inputs // 2),
                 (frf.n_outputs - 1, frf.n_inputs - 1)}:
        ax.loglog(frf.freq, np.abs(frf.H[:, o, i]), color=COLORS["measured"], lw=1)
        ax.loglog(frf.freq, np.abs(H[:, o, i]), lw=1, label=f"model y{o + 1}/u{i + 1}")
    ax.set(xlabel="frequency [Hz]", ylabel="|H| [m/N]", title="Measured (grey) vs fitted FRF")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "fig08_frf_fit.png", dpi=110)
    plt.close(fig)
    # Fig. 9: the first two completed flexible shapes, the region of interest hatched
    XX, YY = np.meshgrid(np.linspace(0.0, stage.lx, 60), np.linspace(0.0, stage.ly, 48))
    pts = np.column_stack([XX.ravel(), YY.ravel()])
    L = shapes(pts)
    inside = stage.wafer.contains(pts).reshape(XX.shape).astype(float)
    nr = fit.model.n_rigid
    flex = list(range(nr, min(nr + 2, L.shape[1])))
    if flex:
        fig, axs9 = plt.subplots(1, len(flex), figsize=(5 * len(flex), 3.8), squeeze=False)
        for ax, j in zip(axs9[0], flex, strict=True):
            cs = ax.pcolormesh(XX, YY, L[:, j].reshape(XX.shape), shading="auto",
                               cmap="RdBu_r")
            ax.contour(XX, YY, inside, levels=[0.5], colors="k", linestyles="--")
            ax.plot(*frf.output_xy.T, "k.", ms=4)
            ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal",
                   title=f"flexible mode {j - nr + 1} (completed)")
            fig.colorbar(cs, ax=ax, label="shape [-]")
        fig.tight_layout()
        fig.savefig(outdir / "fig09_mode_shapes.png", dpi=110)
        plt.close(fig)
    s0 = next(iter(sims.values()))
    figure_reference(outdir, s0)
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    for name, s in sims.items():
        axs[0].plot(s.t, np.max(np.abs(s.e_local), axis=1) * 1e9, color=COLORS[name], lw=1,
                    label=name)
        axs[1].plot(s.t, s.e_z * 1e9, color=COLORS[name], lw=1, label=name)
        axs[2].plot(s.t, s.rms_wafer * 1e9, color=COLORS[name], lw=1, label=name)
    axs[1].plot(s.t, floor["e_z"] * 1e9, "k:", lw=1, label="quasi-static floor")
    axs[0].set(ylabel="max local |e| [nm]", title="Local errors (Fig. 11), e_z (Fig. 12)")
    axs[1].set(ylabel="e_z(rho(t)) [nm]")
    axs[2].set(xlabel="time [s]", ylabel="region RMS [nm]")
    for ax in axs:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "fig12_ez.png", dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------ benchmark config
def _toml(v: Any) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))  # the shortest decimal that reads back to the same double


def write_benchmark_config(path: str | os.PathLike, *, seed: int = 0,
                           noise: float = 0.01) -> Path:
    """Write the benchmark study (paper Sec. 5, ``spatial-hinf demo``) as a configuration.

    ``spatial-hinf study`` on it reproduces ``spatial-hinf demo``'s metrics; every value is
    written explicitly, so it is the template for a configuration of another stage.

    Parameters
    ----------
    path : path-like
        Target file (``.toml``).
    seed, noise : int, float
        The simulated measurement's noise seed and level (as ``demo --seed/--noise``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        On an unwritable target.
    """
    p = output_path("path", path)
    ws = WaferStage()
    c = ws.wafer_center
    sections = {
        "stage": {"lx": ws.lx, "ly": ws.ly, "thickness": ws.thickness, "E": ws.E, "nu": ws.nu,
                  "density": ws.density, "n_truth_flex": ws.n_truth_flex},
        "region": {"shape": "disc", "center": list(c), "radius": ws.wafer_radius},
        "data": {"source": "benchmark", "noise": float(noise), "seed": int(seed)},
        "identification": {"sensor_xy": ws.ident_sensor_xy.tolist(),
                           "actuator_xy": ws.ident_actuator_xy.tolist(), "n_flex": 6,
                           "n_rigid": 3, "weights": "relative"},
        "control": {"actuator_xy": ws.local_actuator_xy.tolist(),
                    "sensor_xy": ws.local_sensor_xy.tolist(), "tau": 5, "Ts": 1e-4,
                    "method": "fast", "ref_modes": [0]},
        "trajectory": {"stroke": 1e-3, "velocity": 0.05, "acceleration": 5.0, "jerk": 5e3,
                       "snap": 1e7, "t_start": 0.02, "duration": 0.3, "poi_center": list(c),
                       "poi_radius": ws.wafer_radius, "period": 0.1, "amplitude": 0.85},
        "truth": {"model": "benchmark"},
        "output": {"dir": "study_out", "controller": "controller"},
    }
    notes = {
        "stage": "plate [0, lx] x [0, ly] (m) and, for the benchmark truth, its material",
        "region": "region D of the spatial norm (eq. 6): disc | rectangle | polygon",
        "data": "source = 'frf' (file = ...), 'time' (files = [...], fs = ...) or "
                "'benchmark'",
        "identification": "layout of the data (rows: x, y in m) and the modal fit",
        "control": "control actuators and 4 local sensors, among the identified ones",
        "trajectory": "point-to-point move in z and the point of interest's sweep",
        "truth": "'benchmark': simulate on the plate; 'identified': on the identified model",
        "output": "directory and controller file stem (.npz, .mat, .json)",
    }
    lines = ["# spatial-hinf study configuration: the benchmark of paper Sec. 5",
             "# (spatial-hinf demo). Run: spatial-hinf study THIS_FILE", ""]
    for t, keys in sections.items():
        lines += [f"# {notes[t]}", f"[{t}]"]
        lines += [f"{k} = {_toml(v)}" for k, v in keys.items()]
        lines.append("")
    text = "\n".join(lines)
    _parse(_toml_loads(text), str(p), p.parent)  # what is written must read back
    return atomic_write(p, lambda fh: fh.write(text), mode="w")
