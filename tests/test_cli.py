"""The command line and study configurations (issue 15, Done-when 3 and 5)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from spatial_hinf import InputError, SolverError, WaferStage
from spatial_hinf.cli import main
from spatial_hinf.config import load_config, run_config, write_benchmark_config


def _run(capsys, *argv):
    try:
        status = main(list(argv))
    except SystemExit as exc:  # argparse exits on bad arguments
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, err


def _one_line_error(err, match):
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert match in lines[0], lines[0]


BAD_ARGS = [
    (("demo", "--noise", "-1"), "--noise: expected a finite non-negative number, found -1"),
    (("demo", "--noise", "nan"), "--noise: expected a finite non-negative number, found nan"),
    (("demo", "--noise", "inf"), "--noise: expected a finite non-negative number"),
    (("demo", "--noise", "x"), "--noise: expected a number, found 'x'"),
    (("demo", "--seed", "-1"), "--seed: expected a non-negative integer, found -1"),
    (("demo", "--seed", "1.5"), "--seed: expected an integer, found '1.5'"),
    (("demo", "--bogus"), "unrecognized arguments: --bogus"),
    (("nocommand",), "invalid choice: 'nocommand'"),
    ((), "the following arguments are required: command"),
    (("study",), "the following arguments are required: config"),
]


@pytest.mark.parametrize("argv, match", BAD_ARGS)
def test_bad_arguments_are_one_line_errors(capsys, argv, match):
    status, _, err = _run(capsys, *argv)
    assert status == 2
    _one_line_error(err, match)


def test_output_directory_is_checked_before_any_work(capsys, tmp_path, monkeypatch):
    import spatial_hinf.simulation as sim

    def no_work(**kw):  # pragma: no cover - reached only if the check fails
        raise AssertionError("the study ran before --out was checked")

    monkeypatch.setattr(sim, "run_study", no_work)
    f = tmp_path / "file"
    f.write_text("x")
    status, _, err = _run(capsys, "demo", "--out", str(f))
    assert status == 2
    _one_line_error(err, "--out: expected a directory, found the existing file")
    status, _, err = _run(capsys, "demo", "--out", str(f / "sub"))
    assert status == 2
    _one_line_error(err, "--out: expected a writable directory")
    cfg = write_benchmark_config(tmp_path / "b.toml")
    status, _, err = _run(capsys, "study", str(cfg), "--out", str(f))
    assert status == 2
    _one_line_error(err, "--out: expected a directory")


def test_failures_exit_1_and_debug_shows_the_traceback(capsys, tmp_path, monkeypatch):
    import spatial_hinf.config as config

    cfg = write_benchmark_config(tmp_path / "b.toml")

    def solver_fails(*a, **k):
        raise SolverError("fast: no gamma level passed\nthe Riccati test")

    monkeypatch.setattr(config, "run_config", solver_fails)
    status, _, err = _run(capsys, "study", str(cfg), "--out", str(tmp_path / "o"))
    assert status == 1
    _one_line_error(err, "spatial-hinf study: failed: fast: no gamma level passed the Riccati")
    with pytest.raises(SolverError):
        main(["study", str(cfg), "--out", str(tmp_path / "o"), "--debug"])

    def defect(*a, **k):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(config, "run_config", defect)
    status, _, err = _run(capsys, "study", str(cfg), "--out", str(tmp_path / "o"))
    assert status == 1
    _one_line_error(err, "internal error (ZeroDivisionError; rerun with --debug")


def test_write_config_is_the_benchmark(capsys, tmp_path):
    p = tmp_path / "bench.toml"
    status, out, _ = _run(capsys, "demo", "--write-config", str(p), "--seed", "3")
    assert status == 0 and "spatial-hinf study" in out
    cfg = load_config(p)
    ws = WaferStage()
    assert np.array_equal(cfg.get("identification", "sensor_xy"), ws.ident_sensor_xy)
    assert np.array_equal(cfg.get("control", "actuator_xy"), ws.local_actuator_xy)
    assert cfg.get("data", "seed") == 3 and cfg.get("region", "radius") == ws.wafer_radius
    status, _, err = _run(capsys, "demo", "--write-config", str(tmp_path / "no" / "x.toml"))
    assert status == 2
    _one_line_error(err, "path: expected a file in an existing directory")


BASE = """
[stage]
lx = 0.46
ly = 0.36
[region]
shape = "disc"
center = [0.23, 0.18]
radius = 0.15
[data]
source = "benchmark"
[identification]
n_flex = 6
[control]
actuator_xy = [[0.035, 0.035], [0.425, 0.035], [0.425, 0.325], [0.035, 0.325]]
sensor_xy = [[0.015, 0.015], [0.445, 0.015], [0.445, 0.345], [0.015, 0.345]]
"""

BAD_CONFIGS = [
    ("[stage\n", "expected a TOML file"),
    (BASE + "[extra]\nx = 1\n", "[extra]: expected one of the tables"),
    (BASE.replace("n_flex = 6", "n_flex = 6\nnflex = 6"), "[identification] nflex: expected "
                                                          "one of the keys"),
    (BASE.replace("lx = 0.46", "lx = -0.46"), "[stage] lx: expected a positive number, found "
                                              "-0.46"),
    (BASE.replace("lx = 0.46", 'lx = "big"'), "[stage] lx: expected a positive number"),
    (BASE.replace("n_flex = 6", "n_flex = 6.5"), "[identification] n_flex: expected an integer"),
    (BASE.replace('shape = "disc"', 'shape = "ellipse"'), "[region] shape: expected one of "
                                                          "'disc'"),
    (BASE.replace('source = "benchmark"', 'source = "guess"'), "[data] source: expected one of"),
    (BASE.replace("radius = 0.15", "radius = 0.15\nx0 = nan"), "[region] x0: expected a number"),
    (BASE.replace("[data]\nsource = \"benchmark\"\n", ""), "[data] source: expected a string, "
                                                          "found no such key"),
    (BASE.replace("center = [0.23, 0.18]", "center = [0.23]"), "[region] center: expected a "
                                                               "point"),
    (BASE.replace("sensor_xy = [[0.015, 0.015],", "sensor_xy = [[0.015, 0.015, 1.0],"),
     "[control] sensor_xy: expected a list of points"),
]


@pytest.mark.parametrize("text, match", BAD_CONFIGS)
def test_config_errors_name_the_key(capsys, tmp_path, text, match):
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(InputError, match="c.toml") as exc:
        load_config(p)
    assert match in str(exc.value)
    status, _, err = _run(capsys, "study", str(p), "--out", str(tmp_path / "o"))
    assert status == 2
    _one_line_error(err, match)


def _cfg(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return load_config(p)


def test_config_values_checked_before_the_study(tmp_path):
    """Values only the study can judge are refused naming the key, before the fit."""
    bad = [
        (BASE.replace("radius = 0.15", "radius = 0.3"), "[stage] lx: expected a plate that "
                                                        "holds the region"),
        (BASE.replace('shape = "disc"', 'shape = "polygon"\nvertices = [[0.0, 0.0], [1.0, 0.0]]'
                      ).replace("center = [0.23, 0.18]\nradius = 0.15\n", ""),
         "[region] polygon: expected a valid polygon"),
        (BASE.replace("sensor_xy = [[0.015, 0.015], ", "sensor_xy = ["), "[control] sensor_xy: "
                                                                          "expected 4 local"),
        (BASE.replace('source = "benchmark"', 'source = "frf"\nfile = "none.uff"'),
         "path: expected an existing FRF file"),
        (BASE.replace('source = "benchmark"', 'source = "time"\nfiles = ["none.npz"]\n'
                      "fs = 1e4"), "[data] files: expected time-record files"),
    ]
    for text, match in bad:
        with pytest.raises(InputError, match=match.replace("[", r"\[").replace("]", r"\]")):
            run_config(_cfg(tmp_path, text), progress=lambda m: None)
    with pytest.raises(InputError, match="cfg: expected a StudyConfig"):
        run_config({"stage": {}})
    with pytest.raises(InputError, match="config: expected an existing TOML file"):
        load_config(tmp_path / "none.toml")


def test_control_layout_must_be_identified(tmp_path):
    """Control actuators and sensors that were not identified are refused by key."""
    ident = ("[identification]\nactuator_xy = [[0.035, 0.035], [0.425, 0.035], [0.425, 0.325],"
             " [0.035, 0.325], [0.32, 0.03]]\nsensor_xy = [[0.015, 0.015], [0.445, 0.015], "
             "[0.445, 0.345], [0.015, 0.345], [0.2, 0.3]]\n")
    def run(control):
        text = control.replace("[identification]\n", ident).replace(
            "[data]\nsource", "[data]\nn_lines = 50\nsource")
        run_config(_cfg(tmp_path, text), progress=lambda m: None)

    with pytest.raises(InputError, match=r"\[control\] actuator_xy: expected points of the "
                                         r"identification layout.*\[\[0.2, 0.2\]\]"):
        run(BASE.replace("actuator_xy = [[0.035, 0.035]", "actuator_xy = [[0.2, 0.2]"))
    with pytest.raises(InputError, match=r"\[control\] sensor_xy: expected points of the "
                                         r"identification layout.*\[\[0.1, 0.1\]\]"):
        run(BASE.replace("sensor_xy = [[0.015, 0.015]", "sensor_xy = [[0.1, 0.1]"))


@pytest.mark.slow
def test_study_reproduces_demo(tmp_path, capsys):
    """Done-when 3: the written-out benchmark config reproduces demo's metrics to 1e-9."""
    cfg = write_benchmark_config(tmp_path / "bench.toml")
    assert main(["demo", "--out", str(tmp_path / "demo"), "--json"]) == 0
    assert main(["study", str(cfg), "--out", str(tmp_path / "study"), "--json"]) == 0
    a = json.loads((tmp_path / "demo" / "metrics.json").read_text())
    b = json.loads((tmp_path / "study" / "metrics.json").read_text())

    def flat(d, p=""):
        for k, v in d.items():
            yield from flat(v, f"{p}{k}.") if isinstance(v, dict) else [(p + k, v)]

    fa, fb = dict(flat(a)), dict(flat(b))
    assert set(fa) == set(fb), set(fa) ^ set(fb)
    for k, v in fa.items():
        if k == "wall_time_s" or k.endswith("solve_time_s"):
            continue
        if isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None:
            assert math.isclose(v, fb[k], rel_tol=1e-9), k
        else:
            assert v == fb[k], k
    for f in ("controller.npz", "controller.mat", "controller.json", "report.md"):
        assert (tmp_path / "study" / f).is_file()


@pytest.mark.slow
def test_a_different_stage_runs_end_to_end(tmp_path):
    """Done-when 3: 0.6 x 0.4 m plate, 5 x 5 sensor grid, 4 actuators, disc of interest."""
    from spatial_hinf import load_design

    gx, gy = np.linspace(0.03, 0.57, 5), np.linspace(0.03, 0.37, 5)
    grid = [[float(x), float(y)] for x in gx for y in gy]
    acts = [[0.05, 0.05], [0.55, 0.05], [0.55, 0.35], [0.05, 0.35]]
    corners = [[0.03, 0.03], [0.57, 0.03], [0.57, 0.37], [0.03, 0.37]]
    text = (f"[stage]\nlx = 0.6\nly = 0.4\n[region]\nshape = \"disc\"\ncenter = [0.3, 0.2]\n"
            f"radius = 0.15\n[data]\nsource = \"benchmark\"\nseed = 3\n[identification]\n"
            f"sensor_xy = {grid}\nactuator_xy = {acts}\nn_flex = 6\n[control]\n"
            f"actuator_xy = {acts}\nsensor_xy = {corners}\n")
    m = run_config(_cfg(tmp_path, text), out=tmp_path / "o", progress=lambda s: None)
    assert m["global"]["peak_ez"] < 0.2 * m["local"]["peak_ez"]
    d = load_design(tmp_path / "o" / "controller.npz")
    assert d.certificate.ok and d.input_map.shape == (1, 1)


def test_data_without_coordinates(tmp_path):
    """FRF files and time records without coordinates need [identification] layouts."""
    from spatial_hinf import FrequencyResponse, write_frf

    frf = FrequencyResponse([10.0, 20.0], np.ones((2, 5, 4)))
    write_frf(frf, tmp_path / "f.mat")
    text = BASE.replace('source = "benchmark"', 'source = "frf"\nfile = "f.mat"')
    with pytest.raises(InputError, match=r"\[identification\] sensor_xy: expected sensor_xy "
                                         r"and actuator_xy \(the data have no coordinates\)"):
        run_config(_cfg(tmp_path, text), progress=lambda m: None)
    text = text.replace("[identification]\n", "[identification]\nsensor_xy = [[0.0, 0.0]]\n"
                        "actuator_xy = [[0.0, 0.0]]\n")
    with pytest.raises(InputError, match=r"\[identification\] sensor_xy: expected 5 points, "
                                         r"one per channel"):
        run_config(_cfg(tmp_path, text), progress=lambda m: None)
    np.savez(tmp_path / "r.npz", u=np.zeros((10, 4)))
    text = BASE.replace('source = "benchmark"', 'source = "time"\nfiles = ["r.npz"]\nfs = 1e4')
    with pytest.raises(InputError, match=r"\[data\] files: expected files with arrays u .* "
                                         r"\['u'\]"):
        run_config(_cfg(tmp_path, text), progress=lambda m: None)
    p = tmp_path / "t.toml"
    p.write_text("data = 1\n")
    with pytest.raises(InputError, match=r"t\.toml: data: expected a table \[data\]"):
        load_config(p)
    with pytest.raises(InputError, match="config: expected a file name"):
        load_config("")


@pytest.mark.slow
def test_identified_truth_polygon_region_csv_data(tmp_path):
    """A measured stage: FRF from a CSV file, a polygon of interest, simulated on the
    identified model (there is no other truth)."""
    from spatial_hinf import write_frf

    ws = WaferStage()
    write_frf(ws.measure_frf(ws.default_freq(800), noise=0.01, seed=5), tmp_path / "m.csv")
    poly = [[0.1, 0.06], [0.36, 0.06], [0.4, 0.3], [0.08, 0.3]]
    text = (BASE.replace('shape = "disc"\ncenter = [0.23, 0.18]\nradius = 0.15',
                         f'shape = "polygon"\nvertices = {poly}')
            .replace('source = "benchmark"', 'source = "frf"\nfile = "m.csv"')
            + '[trajectory]\npoi_center = [0.23, 0.18]\npoi_radius = 0.1\n'
              '[truth]\nmodel = "identified"\n')
    m = run_config(_cfg(tmp_path, text), out=tmp_path / "o", progress=lambda s: None)
    assert m["global"]["peak_ez"] < 0.5 * m["local"]["peak_ez"]
    assert math.isnan(m["noise"]) and m["seed"] is None
