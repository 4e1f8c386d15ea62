"""Reading and writing measured FRFs (issue 15, Done-when 1): UFF58, MAT v5/v7.3, CSV, FRD."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io

from spatial_hinf import FrequencyResponse, InputError, WaferStage, read_frf, write_frf

pyuff = pytest.importorskip("pyuff")


@pytest.fixture(scope="module")
def frf():
    """The benchmark's identification layout, noisy, on a non-uniform grid (with variance)."""
    rng = np.random.default_rng(3)
    f = np.sort(rng.uniform(5.0, 2000.0, 60))
    return WaferStage().measure_frf(freq=f, noise=0.01, seed=4)


@pytest.fixture(scope="module")
def small(frf):
    """6 outputs x 3 inputs of it: UFF writes one dataset per pair, so keep the files small."""
    return FrequencyResponse(frf.freq, frf.H[:, :6, :3], output_xy=frf.output_xy[:6],
                             input_xy=frf.input_xy[:3], variance=frf.variance[:, :6, :3])


def _same(a, b, rtol_f=0.0, rtol_h=0.0):
    assert a.H.shape == b.H.shape
    assert np.all(np.abs(a.freq - b.freq) <= rtol_f * b.freq)
    assert np.all(np.abs(a.H - b.H) <= rtol_h * np.abs(b.H))
    for k in ("output_xy", "input_xy"):
        assert np.array_equal(getattr(a, k), getattr(b, k))


@pytest.mark.parametrize("fmt, suffix", [("mat", ".mat"), ("mat73", ".mat"), ("csv", ".csv")])
def test_roundtrip_is_exact(frf, tmp_path, fmt, suffix):
    p = write_frf(frf, tmp_path / f"frf{suffix}", format=fmt)
    back = read_frf(p)  # the format is recognised from the file (v7.3: HDF5 signature)
    _same(back, frf)
    assert np.array_equal(back.variance, frf.variance)


def test_mat73_is_hdf5_as_matlab_writes_it(frf, tmp_path):
    import h5py

    p = write_frf(frf, tmp_path / "v73.mat", format="mat73")
    assert p.read_bytes()[:10] == b"MATLAB 7.3"
    with h5py.File(p, "r") as fh:
        # MATLAB is column-major: H (n_freq, n_out, n_in) is stored as (n_in, n_out, n_freq)
        assert fh["H"].shape == (8, 34, 60)
        assert fh["H"].attrs["MATLAB_class"] == b"double"
    with pytest.raises((ValueError, NotImplementedError)):  # not a v5 file for scipy
        scipy.io.loadmat(p)


def test_uff_roundtrip_to_the_format_precision(small, tmp_path):
    b = read_frf(write_frf(small, tmp_path / "bin.uff", binary=True))
    _same(b, small)  # binary dataset 58: doubles
    a = read_frf(write_frf(small, tmp_path / "ascii.unv"))
    # ASCII: the abscissa is written %13.5e (6 significant digits), the data %20.11e;
    # receptance data are stored as is, so only the rounding of each field remains
    _same(a, small, rtol_f=5e-6, rtol_h=5e-11)
    assert np.abs(a.freq / small.freq - 1).max() > 1e-9  # the axis really is rounded
    assert a.variance is None  # UFF58 carries no variance


def test_frd_roundtrip(frf):
    d = frf.to_frd()
    assert np.asarray(d.frdata).shape == (34, 8, 60)
    assert np.array_equal(d.omega, 2 * np.pi * frf.freq)
    back = FrequencyResponse.from_frd(d, output_xy=frf.output_xy, input_xy=frf.input_xy)
    assert np.array_equal(back.H, frf.H)
    # Hz -> rad/s -> Hz is a multiplication and a division: exact to one rounding
    assert np.abs(back.freq / frf.freq - 1).max() <= 2.3e-16
    d2 = back.to_frd()
    assert np.array_equal(d2.omega, d.omega) and np.array_equal(d2.frdata, d.frdata)
    with pytest.raises(InputError, match="frd: expected a control.FrequencyResponseData"):
        FrequencyResponse.from_frd(frf)


def _pyuff_accelerance(frf, path, *, units="Hz", dirs=(3, 3), binary=0, geometry=True):
    """Accelerance written with pyuff's own writer, one dataset 58 per pair."""
    w = 2 * np.pi * frf.freq
    x = w if units == "rad/s" else frf.freq
    A = -(w ** 2)[:, None, None] * frf.H
    no, ni = frf.n_outputs, frf.n_inputs
    sets = []
    if geometry:
        nodes = list(range(1, no + 1)) + list(range(101, 101 + ni))
        xy = np.vstack([frf.output_xy, frf.input_xy])
        sets.append(pyuff.prepare_2411(node_nums=nodes, def_cs=[0] * len(nodes),
                                       disp_cs=[0] * len(nodes), color=[0] * len(nodes),
                                       x=xy[:, 0], y=xy[:, 1], z=np.zeros(len(nodes))))
    # reversed order in the file: the reader must sort by node
    for o in reversed(range(no)):
        for i in range(ni):
            sign = np.sign(dirs[0]) * np.sign(dirs[1])
            sets.append(pyuff.prepare_58(
                binary=binary, func_type=4, rsp_node=o + 1, rsp_dir=dirs[0], ref_node=101 + i,
                ref_dir=dirs[1], data=sign * A[:, o, i], x=x, abscissa_spacing=0,
                abscissa_spec_data_type=18, abscissa_axis_units_lab=units,
                ordinate_spec_data_type=12, orddenom_spec_data_type=13, id1="test"))
    pyuff.UFF(str(path)).write_sets(sets, mode="add")
    return path


@pytest.mark.parametrize("units, dirs", [("Hz", (3, 3)), ("rad/s", (-3, 3))])
def test_pyuff_written_accelerance(small, tmp_path, units, dirs):
    """Done-when 1: a file from pyuff's own writer, accelerance on a non-uniform grid,
    reads to the FrequencyResponse of the arrays that went in (file geometry: 2411)."""
    p = _pyuff_accelerance(small, tmp_path / "acc.uff", units=units, dirs=dirs, binary=1)
    back = read_frf(p)
    # binary: H = A / (j w)^2 recovers the receptance to a few roundings
    assert np.array_equal(back.output_xy, small.output_xy)
    assert np.array_equal(back.input_xy, small.input_xy)
    _same(back, small, rtol_f=3e-16, rtol_h=1e-15)
    with pytest.raises(InputError, match="response: expected the quantity the file states "
                                         r"\('acceleration'\)"):
        read_frf(p, response="displacement")


def test_pyuff_ascii_accelerance(small, tmp_path):
    p = _pyuff_accelerance(small, tmp_path / "acc_ascii.uff", binary=0)
    back = read_frf(p)
    # the rounded axis (6 digits) enters w^2 of the conversion: 2 x 5e-6 relative
    _same(back, small, rtol_f=5e-6, rtol_h=1.2e-5)


def test_geometry_table_order_and_scale(small, tmp_path):
    p = _pyuff_accelerance(small, tmp_path / "nogeo.uff", binary=1, geometry=False)
    back = read_frf(p, outputs=[3, 1], inputs=[102])
    assert back.output_xy is None and back.H.shape == (60, 2, 1)
    assert np.allclose(back.H[:, 0, 0], small.H[:, 2, 1], rtol=1e-15)
    table = {n: (0.01 * n, 0.02) for n in (1, 3, 102)}
    back = read_frf(p, outputs=[3, 1], inputs=[102], geometry=table)
    assert np.array_equal(back.output_xy, [[0.03, 0.02], [0.01, 0.02]])
    rows = np.array([[n, *xy] for n, xy in table.items()])
    assert np.array_equal(read_frf(p, outputs=[3, 1], inputs=[102], geometry=rows).input_xy,
                          [[1.02, 0.02]])
    g = read_frf(p, outputs=[1], inputs=[101], scale=9.81)
    assert np.allclose(g.H[:, 0, 0], 9.81 * small.H[:, 0, 0], rtol=1e-14)
    with pytest.raises(InputError, match=r"geometry: expected coordinates of every output "
                                         r"node, found none for nodes \[1\]"):
        read_frf(p, outputs=[3, 1], inputs=[102], geometry={3: (0, 0), 102: (0, 0)})


def test_write_other_quantities(small, tmp_path):
    for q in ("velocity", "acceleration"):
        p = write_frf(small, tmp_path / f"{q}.csv", response=q)
        assert f"# response {q}" in p.read_text()
        back = read_frf(p)
        _same(back, small, rtol_h=1e-15)
        assert np.allclose(back.variance, small.variance, rtol=1e-14)


def test_csv_layout_and_rad_per_s(tmp_path):
    p = tmp_path / "w.csv"
    w = 2 * np.pi * np.array([10.0, 20.0])
    p.write_text("# a comment\n# response velocity\n# output_xy 7 0.1 0.2\n"
                 "# input_xy 9 0.3 0.4\nomega_rad_s,output,input,re,im\n"
                 f"{float(w[1])!r},7,9,0.0,2.0\n{float(w[0])!r},7,9,0.0,1.0\n")
    back = read_frf(p)
    assert np.allclose(back.freq, [10.0, 20.0], rtol=1e-15)
    # V = j w H  ->  H = V / (j w): 1j / (j w) = 1 / w
    assert np.allclose(back.H[:, 0, 0], [1.0 / w[0], 2.0 / w[1]], rtol=1e-15)
    assert np.array_equal(back.output_xy, [[0.1, 0.2]]) and np.array_equal(back.input_xy,
                                                                            [[0.3, 0.4]])


def test_mat_from_matlab_conventions(tmp_path):
    """MATLAB's frd order (out, in, freq), omega in rad/s; a dropped trailing dimension."""
    w = 2 * np.pi * np.array([1.0, 2.0, 4.0])
    H = np.arange(6).reshape(2, 1, 3) + 1j  # (n_out, n_in, n_freq)
    scipy.io.savemat(tmp_path / "m.mat", {"omega": w, "H": H})
    back = read_frf(tmp_path / "m.mat", layout="oif")
    assert back.H.shape == (3, 2, 1)
    assert np.array_equal(back.H[:, :, 0], H[:, 0, :].T)
    assert np.allclose(back.freq, [1.0, 2.0, 4.0], rtol=1e-15)
    # MATLAB saves a (n_freq, n_out, 1) array as (n_freq, n_out)
    scipy.io.savemat(tmp_path / "d.mat", {"freq": [1.0, 2.0, 4.0], "H": H[:, 0, :].T})
    assert read_frf(tmp_path / "d.mat").H.shape == (3, 2, 1)
    scipy.io.savemat(tmp_path / "n.mat", {"freq": [1.0, 2.0], "H": np.ones((2, 2, 1)),
                                          "output_nodes": [5, 6], "input_nodes": [1],
                                          "response": "displacement"})
    back = read_frf(tmp_path / "n.mat", geometry={5: (0, 0), 6: (1, 0), 1: (0, 1)},
                    outputs=[6])
    assert np.array_equal(back.output_xy, [[1.0, 0.0]])


# ---------------------------------------------------------------------------- bad input
def _bad(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


BAD_CSV = [
    ("", "no data"),
    ("freq,output,input,re,im\n", "the CSV header freq_hz"),
    ("freq_hz,output,input,re,im\n1,1,1,0\n", r"line 2 .* \(4 columns\)"),
    ("freq_hz,output,input,re,im\n1,x,1,0,0\n", "line 2"),
    ("# output_xy 1 a b\nfreq_hz,output,input,re,im\n1,1,1,0,0\n", "line 1"),
    ("# response force\nfreq_hz,output,input,re,im\n1,1,1,0,0\n",
     r"response \(line 1 of .*bad\.csv\): expected one of"),
    ("freq_hz,output,input,re,im\n1,1,1,0,0\n2,1,1,0,0\n1,2,1,0,0\n", "one frequency grid"),
    ("freq_hz,output,input,re,im\n1,1,1,0,0\n1,2,2,0,0\n", "function for every output/input"),
    ("freq_hz,output,input,re,im\n1,1,1,0,0\n1,1,1,0,0\n", "strictly increasing"),
    ("# output_xy 1 0 0\n# input_xy 1 1 1\nfreq_hz,output,input,re,im\n1,1,1,0,0\n",
     "one position per node"),
    ("freq_hz,output,input,re,im\n1,1,1,nan,0\n", "finite values"),
]


@pytest.mark.parametrize("text, match", BAD_CSV)
def test_bad_csv_names_the_file(tmp_path, text, match):
    with pytest.raises(InputError, match=match) as exc:
        read_frf(_bad(tmp_path, "bad.csv", text))
    assert "bad.csv" in str(exc.value) or "response" in str(exc.value)


def test_bad_mat_and_uff_files(small, tmp_path):
    with pytest.raises(InputError, match=r"path: expected a MATLAB .mat file, found .*x\.mat"):
        read_frf(_bad(tmp_path, "x.mat", "not a mat file at all, just text"))
    scipy.io.savemat(tmp_path / "k.mat", {"freq": [1.0], "omega": [1.0], "H": [[[1.0]]]})
    with pytest.raises(InputError, match=r"exactly one of freq .* variables \['H', 'freq', "):
        read_frf(tmp_path / "k.mat")
    scipy.io.savemat(tmp_path / "s.mat", {"freq": [1.0, 2.0], "H": np.ones((3, 1, 1))})
    with pytest.raises(InputError, match=r"H with 2 frequency lines in layout 'fio'"):
        read_frf(tmp_path / "s.mat")
    scipy.io.savemat(tmp_path / "r.mat", {"freq": [1.0], "H": np.ones((1, 1, 1)),
                                          "response": "force"})
    with pytest.raises(InputError, match=r"response one of .* found 'force' in"):
        read_frf(tmp_path / "r.mat")
    scipy.io.savemat(tmp_path / "nn.mat", {"freq": [1.0], "H": np.ones((1, 2, 1)),
                                           "output_nodes": [1, 2, 3]})
    with pytest.raises(InputError, match=r"expected 2 output_nodes, found 3"):
        read_frf(tmp_path / "nn.mat")
    scipy.io.savemat(tmp_path / "nod.mat", {"freq": [1.0], "H": np.ones((1, 2, 1))})
    with pytest.raises(InputError, match=r"outputs: expected None \(the file .* has no "
                                         r"output_nodes\)"):
        read_frf(tmp_path / "nod.mat", outputs=[1])
    h5 = tmp_path / "h.mat"
    raw = write_frf(small, h5, format="mat73").read_bytes()
    (tmp_path / "t.mat").write_bytes(raw[:2000])
    with pytest.raises(InputError, match=r"v7\.3 \(HDF5\) .mat file, found .*t\.mat"):
        read_frf(tmp_path / "t.mat")
    with pytest.raises(InputError, match=r"path: expected .*UFF.*u\.uff"):
        read_frf(_bad(tmp_path, "u.uff", "    -1\n    58\ngarbage\n"))
    good = _pyuff_accelerance(small, tmp_path / "g.uff", binary=1, geometry=False).read_bytes()
    (tmp_path / "cut.uff").write_bytes(good[:len(good) // 3 + 100])  # inside a dataset
    with pytest.raises(InputError, match=r"path: expected .*cut\.uff"):
        read_frf(tmp_path / "cut.uff")
    (tmp_path / "e.uff").write_text("")
    with pytest.raises(InputError, match=r"at least one FRF .* none in .*e\.uff"):
        read_frf(tmp_path / "e.uff")
    p = _pyuff_accelerance(small, tmp_path / "a.uff", binary=1, geometry=False)
    with pytest.raises(InputError, match=r"outputs: expected nodes present in the file"):
        read_frf(p, outputs=[99])
    with pytest.raises(InputError, match=r"outputs: expected distinct node numbers"):
        read_frf(p, outputs=[1, 1])
    with pytest.raises(InputError, match=r"inputs: expected a sequence of node numbers"):
        read_frf(p, inputs=["a"])
    mixed = tmp_path / "mixed.uff"
    sets = [pyuff.prepare_58(binary=1, func_type=4, rsp_node=1, rsp_dir=3, ref_node=2,
                             ref_dir=3, data=np.ones(3) + 0j, x=np.array([1.0, 2.0, 3.0]),
                             abscissa_spacing=0, abscissa_spec_data_type=18,
                             abscissa_axis_units_lab=u, ordinate_spec_data_type=t,
                             orddenom_spec_data_type=13) for u, t in (("Hz", 12), ("rad/s", 8))]
    pyuff.UFF(str(mixed)).write_sets(sets, mode="add")
    with pytest.raises(InputError, match="one response quantity for every function"):
        read_frf(mixed)
    sets[1]["ordinate_spec_data_type"] = 12
    mixed.unlink()
    pyuff.UFF(str(mixed)).write_sets(sets, mode="add")
    with pytest.raises(InputError, match="one abscissa unit for every function"):
        read_frf(mixed)
    sets[1]["abscissa_axis_units_lab"] = "Hz"
    mixed.unlink()
    pyuff.UFF(str(mixed)).write_sets(sets, mode="add")
    with pytest.raises(InputError, match=r"one function per output/input pair"):
        read_frf(mixed)


def test_bad_options(frf, tmp_path):
    p = write_frf(frf, tmp_path / "ok.csv")
    for kw, match in [({"format": "xls"}, "format: expected one of"),
                      ({"response": "force"}, "response: expected one of"),
                      ({"scale": 0.0}, "scale: expected a finite non-zero"),
                      ({"scale": "2"}, "scale: expected a finite non-zero"),
                      ({"direction": 4}, "direction: expected 1, 2 or 3"),
                      ({"layout": "x"}, "layout: expected 'fio'"),
                      ({"geometry": np.zeros((2, 2))}, r"geometry: expected a mapping"),
                      ({"geometry": {1.5: (0, 0)}}, "geometry: expected integer node numbers"),
                      ({"geometry": {1: (0, 0, 0)}}, r"geometry\[1\]: expected shape \(2\)")]:
        with pytest.raises(InputError, match=match):
            read_frf(p, **kw)
    with pytest.raises(InputError, match="format: expected a format, or a file ending in"):
        read_frf(_bad(tmp_path, "x.txt", "1"))
    with pytest.raises(InputError, match="path: expected an existing FRF file"):
        read_frf(tmp_path / "none.csv")
    with pytest.raises(InputError, match="path: expected a file name"):
        read_frf("")
    with pytest.raises(InputError, match="frf: expected a FrequencyResponse"):
        write_frf(None, tmp_path / "a.csv")
    with pytest.raises(InputError, match="output_nodes: expected 34 distinct positive"):
        write_frf(frf, tmp_path / "a.csv", output_nodes=[1, 2])
    with pytest.raises(InputError, match="input_nodes: expected 8 integer node numbers"):
        write_frf(frf, tmp_path / "a.csv", input_nodes="abcdefgh")
    with pytest.raises(InputError, match=r"input_nodes: expected node numbers apart from"):
        write_frf(frf, tmp_path / "a.csv", input_nodes=range(1, 9))
    with pytest.raises(InputError, match="path: expected a file in an existing directory"):
        write_frf(frf, tmp_path / "no" / "a.csv")
