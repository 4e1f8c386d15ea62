"""Design files and controller export (issue 15): digests, damaged files, bad arguments."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io

from spatial_hinf import (
    CertificateError,
    InputError,
    ModalModel,
    WaferStage,
    design_global_feedforward,
    design_local_feedforward,
    load_design,
)
from spatial_hinf._files import digest
from spatial_hinf.feedforward import MAX_TAU


@pytest.fixture(scope="module")
def ws():
    return WaferStage()


@pytest.fixture(scope="module")
def model(ws):
    return ws.model(6).select(inputs=range(4))


@pytest.fixture(scope="module")
def shapes(ws):
    return lambda xy: ws.truth_shapes(xy, 9)


@pytest.fixture(scope="module")
def glob(ws, model, shapes):
    return design_global_feedforward(model, shapes, ws.wafer)


@pytest.fixture(scope="module")
def loc(ws, model):
    return design_local_feedforward(model, ws.local_sensor_xy)


@pytest.fixture(scope="module")
def saved(glob, tmp_path_factory):
    return glob.save(tmp_path_factory.mktemp("design") / "ff")


def _read(path):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    return arrays, json.loads(str(arrays.pop("header")))


def _write(path, arrays, header):
    np.savez(path, header=np.array(json.dumps(header)), **arrays)
    return path


def test_roundtrip_is_exact(glob, saved):
    back = load_design(saved)
    assert back.gamma == pytest.approx(glob.gamma, rel=1e-9)
    r = np.linspace(0, 1, 500)
    assert np.array_equal(back.apply(r), glob.apply(r))
    assert back.tau == glob.tau and back.settings == json.loads(json.dumps(glob.settings))


ARRAYS = [f"{s}_{p}" for s in ("Q", "M", "K", "P", "prefilter") for p in "ABCD"] + ["input_map"]
HEADER = ["format", "kind", "tau", "Ts", "half_sample", "method", "status", "gamma",
          "dc_error", "wall_time", "nmeas", "ncon", "certificate", "settings"]


@pytest.mark.parametrize("name", ARRAYS)
def test_any_changed_array_is_refused(saved, tmp_path, name):
    arrays, header = _read(saved)
    a = arrays[name].copy()
    if a.size:
        a.flat[a.size // 2] += 1e-9 * max(1.0, abs(a.flat[a.size // 2]))
    else:
        a = np.zeros((a.shape[0] + 1, *a.shape[1:]))
    arrays[name] = a
    with pytest.raises(InputError, match=rf"bad\.npz whose array '{name}' does not match"):
        load_design(_write(tmp_path / "bad.npz", arrays, header))


def _changed(value):
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)):
        return value * 1.5 + 1
    if isinstance(value, str):
        return value + "x"
    return {**value, "extra": 1}


@pytest.mark.parametrize("name", HEADER)
def test_any_changed_header_field_is_refused(saved, tmp_path, name):
    arrays, header = _read(saved)
    header[name] = _changed(header[name])
    if name == "format":  # another format is refused before its digest is looked at
        match = "format 'spatial_hinf.FeedforwardDesign/2x'"
    else:
        match = rf"bad\.npz whose header field '{name}' does not match"
    with pytest.raises(InputError, match=match):
        load_design(_write(tmp_path / "bad.npz", arrays, header))


def test_removed_or_added_fields_are_refused(saved, tmp_path):
    arrays, header = _read(saved)
    extra = {**arrays, "Z": np.zeros(2)}
    with pytest.raises(InputError, match="unexpected array 'Z'"):
        load_design(_write(tmp_path / "a.npz", extra, header))
    del arrays["K_B"]
    with pytest.raises(InputError, match="array 'K_B' missing"):
        load_design(_write(tmp_path / "b.npz", arrays, header))


def test_forged_digests_still_meet_the_certificate(saved, tmp_path):
    """A file edited with recomputed digests loads only if the controller re-certifies."""
    arrays, header = _read(saved)
    arrays["Q_D"] = arrays["Q_D"] * 1.5
    header["digests"]["arrays"]["Q_D"] = digest(arrays["Q_D"])
    with pytest.raises(CertificateError, match="verification|gamma"):
        load_design(_write(tmp_path / "forged.npz", arrays, header))


def test_version_1_file_warns_and_loads(saved, tmp_path, glob):
    arrays, header = _read(saved)
    del header["digests"]
    header["format"] = "spatial_hinf.FeedforwardDesign/1"
    with pytest.warns(RuntimeWarning, match="no field digests"):
        back = load_design(_write(tmp_path / "v1.npz", arrays, header))
    assert back.gamma == pytest.approx(glob.gamma, rel=1e-9)


def test_damaged_files_name_the_file(saved, tmp_path):
    raw = saved.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(InputError, match=r"trunc\.npz.*cannot be read"):
        load_design(tmp_path / "trunc.npz")
    for k, pos in enumerate(np.linspace(200, len(raw) - 200, 12).astype(int)):
        flipped = bytearray(raw)
        flipped[pos] ^= 0x10
        p = tmp_path / f"flip{k}.npz"
        p.write_bytes(bytes(flipped))
        with pytest.raises(InputError, match=rf"flip{k}\.npz"):
            load_design(p)
    np.save(tmp_path / "arr.npy", np.zeros(3))
    with pytest.raises(InputError, match=r"arr\.npy.*single \.npy array"):
        load_design(tmp_path / "arr.npy")
    (tmp_path / "text.npz").write_text("not a design\n")
    with pytest.raises(InputError, match=r"text\.npz.*cannot be read"):
        load_design(tmp_path / "text.npz")
    arrays, header = _read(saved)
    np.savez(tmp_path / "hdr.npz", header=np.array("{not json"), **arrays)
    with pytest.raises(InputError, match=r"hdr\.npz with an unreadable header"):
        load_design(tmp_path / "hdr.npz")
    np.savez(tmp_path / "list.npz", header=np.array("[1, 2]"), **arrays)
    with pytest.raises(InputError, match=r"list\.npz with a header of type list"):
        load_design(tmp_path / "list.npz")
    np.savez(tmp_path / "nohdr.npz", **arrays)
    with pytest.raises(InputError, match=r"nohdr\.npz with keys"):
        load_design(tmp_path / "nohdr.npz")
    with pytest.raises(InputError, match="path: expected an existing file"):
        load_design(tmp_path / "missing.npz")


@pytest.mark.parametrize("rtol", [float("nan"), -1.0, 0.0, 1.0, "x"])
def test_load_rtol_validated(saved, rtol):
    with pytest.raises(InputError, match="rtol: expected"):
        load_design(saved, rtol=rtol)


def test_apply_and_save_arguments(glob, tmp_path):
    with pytest.raises(InputError, match="r: expected at least one sample"):
        glob.apply([])
    with pytest.raises(InputError, match="path: expected a file name"):
        glob.save("")
    with pytest.raises(InputError, match="path: expected a file name"):
        glob.save(None)
    with pytest.raises(InputError, match="not a directory"):
        glob.save(tmp_path)
    with pytest.raises(InputError, match="existing directory"):
        glob.save(tmp_path / "nope" / "ff.npz")


def _run_export(doc, r):
    """A plain numpy implementation of the exported controller, sample by sample."""
    tau, half = int(doc["tau"]), bool(doc["half_sample"])
    n = r.shape[0]
    blocks = [doc[name] for name in doc["order"]]
    states = [np.zeros(b["A"].shape[0]) for b in blocks]
    u = np.empty((n, blocks[-1]["D"].shape[0]))
    for k in range(n):
        i, j = min(k + tau, n - 1), min(k + tau + 1, n - 1)
        v = 0.5 * (r[i] + r[j]) if half else r[i]
        for b, x in zip(blocks, states, strict=True):
            y = b["C"] @ x + b["D"] @ v
            x[:] = b["A"] @ x + b["B"] @ v
            v = y
        u[k] = v
    return u


def _load_json(path):
    raw = json.loads(path.read_text())

    def arr(v):
        return np.asarray(v["data"], dtype=float).reshape(v["shape"])

    doc = {k: raw[k] for k in ("tau", "half_sample", "order")}
    for name in doc["order"]:
        doc[name] = {p: arr(raw[name][p]) for p in "ABCD"}
    doc["test_r"], doc["test_u"] = arr(raw["test_r"]), arr(raw["test_u"])
    return doc


@pytest.mark.parametrize("which", ["glob", "loc"])
def test_export_reproduces_apply(which, request, tmp_path):
    """Issue 15, Done-when 4: a numpy loop over the exported matrices equals apply()."""
    d = request.getfixturevalue(which)
    assert d.half_sample  # the half-sample rule is exercised
    js = _load_json(d.export(tmp_path / "k.json"))
    u_ref = d.apply(js["test_r"])
    scale = np.abs(u_ref).max()
    assert np.abs(js["test_u"] - u_ref).max() <= 1e-12 * scale
    assert np.abs(_run_export(js, js["test_r"]) - u_ref).max() <= 1e-12 * scale
    assert js["order"] == ["input_map", "prefilter", "Q", "M"]
    raw = scipy.io.loadmat(d.export(tmp_path / "k.mat"), simplify_cells=True)
    mat = {"tau": raw["tau"], "half_sample": raw["half_sample"], "order": js["order"]}
    for name in js["order"]:
        mat[name] = {p: np.asarray(raw[name][p], dtype=float).reshape(js[name][p].shape)
                     for p in "ABCD"}
        for p in "ABCD":
            assert np.array_equal(mat[name][p], js[name][p])
    r = np.asarray(raw["test_r"], dtype=float).reshape(js["test_r"].shape)
    assert np.abs(_run_export(mat, r) - u_ref).max() <= 1e-12 * scale


def test_export_arguments(glob, tmp_path):
    with pytest.raises(InputError, match=r"path: expected a file name ending in \.mat or \.json"):
        glob.export(tmp_path / "k.txt")
    with pytest.raises(InputError, match="r: expected finite values"):
        glob.export(tmp_path / "k.json", r=[0.0, np.nan])


# ------------------------------------------------------- the design functions' arguments
@pytest.mark.parametrize("refs, found", [((-1,), r"\(-1,\)"), ((0.5,), r"\(0\.5,\)"),
                                         (0, "0"), ((99,), r"\(99,\)"), ((True,), r"\(True,\)"),
                                         ((0, 0), r"\(0, 0\)"), ((), r"\(\)")])
def test_ref_modes_validated(ws, model, shapes, refs, found):
    for design in (lambda: design_global_feedforward(model, shapes, ws.wafer, ref_modes=refs),
                   lambda: design_local_feedforward(model, ws.local_sensor_xy, ref_modes=refs)):
        with pytest.raises(InputError, match=rf"ref_modes: expected a non-empty .* found {found}"):
            design()


def test_model_validated(ws, model, shapes):
    for design in (lambda m: design_global_feedforward(m, shapes, ws.wafer),
                   lambda m: design_local_feedforward(m, ws.local_sensor_xy)):
        with pytest.raises(InputError, match="model: expected a ModalModel, found NoneType"):
            design(None)
        z = model.zeta.copy()
        z[4] = 0.0
        undamped = ModalModel(model.omega, model.R, model.L_hat, zeta=z, n_rigid=3,
                              sensor_xy=model.sensor_xy, actuator_xy=model.actuator_xy)
        with pytest.raises(InputError,
                           match=r"model: expected positive damping .* mode\(s\) \[4\]"):
            design(undamped)


def test_shapes_must_match_the_model(ws, model):
    with pytest.raises(InputError, match="shapes: expected 9 mode shapes.* found 12 shapes"):
        design_global_feedforward(model, lambda xy: ws.truth_shapes(xy, 12), ws.wafer)
    with pytest.raises(InputError, match="shapes: expected 9 mode shapes at 4 points"):
        design_local_feedforward(model, ws.local_sensor_xy,
                                 shapes=lambda xy: ws.truth_shapes(xy, 12))


@pytest.mark.parametrize("tau", [MAX_TAU + 1, 10 ** 6])
def test_preview_is_bounded(ws, model, shapes, tau):
    with pytest.raises(InputError, match=rf"tau: expected a preview of at most MAX_TAU = "
                                         rf"{MAX_TAU}.* found {tau}"):
        design_global_feedforward(model, shapes, ws.wafer, tau=tau)


def test_export_without_prefilter(ws, model, shapes, tmp_path):
    """An explicit W_r0 puts the whole weight in Q: no prefilter block is exported."""
    from spatial_hinf import default_reference_weight

    d = design_global_feedforward(model, shapes, ws.wafer, W_r0=default_reference_weight())
    assert d.prefilter is None
    js = _load_json(d.export(tmp_path / "k.json"))
    assert js["order"] == ["input_map", "Q", "M"]
    u_ref = d.apply(js["test_r"])
    assert np.array_equal(js["test_u"], u_ref)
    # with the boost (DC gain 1e6 on poles at 0.3 Hz) inside Q, rounding in another order
    # (B @ u per sample instead of u @ B.T at once) is amplified by Q's slow states: the
    # loop agrees to ~6e-9 of the peak force, against 1e-13 for the default split with
    # the boost's inverse as prefilter (test_export_reproduces_apply)
    err = np.abs(_run_export(js, js["test_r"]) - u_ref).max() / np.abs(u_ref).max()
    assert err <= 1e-7
