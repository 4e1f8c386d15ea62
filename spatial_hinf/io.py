"""Measured FRFs in and out: UFF/UNV dataset 58, MATLAB ``.mat`` (v5 and v7.3) and CSV.

:func:`read_frf` returns a :class:`spatial_hinf.FrequencyResponse` (frequencies in Hz,
receptance ``(n_freq, n_out, n_in)`` in m/N, DESIGN.md section 2) from any of

* **UFF/UNV** (``.uff``, ``.unv``): one dataset 58 ("function at nodal DOF", function
  type 4, FRF) per response/reference pair, ASCII or binary, read with ``pyuff``
  (``pip install "spatial-hinf[io]"``). The response node and direction (record 6) give
  the output, the reference node and direction the input; a negative direction flips
  the sign. The abscissa is in Hz unless its unit label (record 8) says rad/s. The
  ordinate type (record 9: 8 displacement, 11 velocity, 12 acceleration) says what was
  measured. Node coordinates come from the file's dataset 15 or 2411 when it has one.
  Unit exponents and dataset 164 are not read: data are taken as SI (``scale``
  converts, e.g. ``scale=9.81`` for accelerance in g/N).
* **MATLAB** (``.mat``): variables ``freq`` (Hz) or ``omega`` (rad/s), ``H`` complex
  ``(n_freq, n_out, n_in)`` (``layout="oif"``: ``(n_out, n_in, n_freq)``, MATLAB's
  ``frd`` ``ResponseData`` order), optional ``variance`` (same shape as ``H``),
  ``output_xy`` ``(n_out, 2)``, ``input_xy`` ``(n_in, 2)`` in m, ``output_nodes``,
  ``input_nodes`` (node numbers for ``geometry``) and ``response`` (a string). Version 7.3
  files are HDF5 (read with ``h5py``; MATLAB stores arrays transposed, complex numbers
  as ``real``/``imag`` pairs).
* **CSV** (``.csv``): one row per frequency line and channel pair, the header row
  ``freq_hz,output,input,re,im`` (``omega_rad_s`` instead of ``freq_hz`` for rad/s; an
  optional last column ``variance``). ``output`` and ``input`` are integer node
  numbers. Lines starting with ``#`` are comments, except ``# response <quantity>``,
  ``# output_xy <node> <x> <y>`` and ``# input_xy <node> <x> <y>``, the file's own
  statement of the measured quantity and geometry.

Outputs and inputs are ordered by node number unless ``outputs=``/``inputs=`` give the
order; a ``geometry`` table (node -> ``(x, y)`` in m) overrides the file's geometry.
Velocity or acceleration data are converted to receptance, ``H = V / (j w)`` or
``H = A / (j w)^2``. :func:`write_frf` writes the same formats (UFF with pyuff's own
writer), so every format round-trips; UFF's ASCII form keeps six significant digits
of the abscissa and twelve of the data, its binary form (``binary=True``) is exact.
"""

from __future__ import annotations

import csv
import io as _io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._files import READ_ERRORS, atomic_write, output_path
from ._validate import as_array, fail
from .errors import InputError
from .modal import FrequencyResponse

__all__ = ["read_frf", "write_frf"]

FORMATS = ("uff", "mat", "mat73", "csv")
_SUFFIX = {".uff": "uff", ".unv": "uff", ".mat": "mat", ".csv": "csv"}
#: Power ``p`` of ``j omega`` between the measured quantity and receptance (``(j w)^p H``).
RESPONSES = {"displacement": 0, "velocity": 1, "acceleration": 2}
#: UFF specific data types (record 9) of the three response quantities.
UFF_RESPONSE = {8: "displacement", 11: "velocity", 12: "acceleration"}
_UFF_CODE = {v: k for k, v in UFF_RESPONSE.items()}
_LAYOUTS = ("fio", "oif")
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _require(module: str) -> Any:
    try:
        return __import__(module)
    except ImportError:  # pragma: no cover - the test extra installs both
        raise InputError(f"format: {module} is needed for this format; install it with "
                         'pip install "spatial-hinf[io]"') from None


def _is_hdf5(p: Path) -> bool:
    """HDF5 signature at offset 0 or a power-of-two userblock (MATLAB 7.3 uses 512)."""
    with open(p, "rb") as fh:
        head = fh.read(4096 + 8)
    return any(head[o:o + 8] == _HDF5_SIGNATURE for o in (0, 512, 1024, 2048, 4096))


def _format(path: Path, format: str | None, reading: bool) -> str:
    if format is not None:
        if format not in FORMATS:
            raise fail("format", "one of " + ", ".join(map(repr, FORMATS)), repr(format))
        return format
    fmt = _SUFFIX.get(path.suffix.lower())
    if fmt is None:
        raise fail("format", "a format, or a file ending in .uff, .unv, .mat or .csv",
                   repr(path.name))
    if fmt == "mat" and reading and _is_hdf5(path):
        return "mat73"
    return fmt


def _response(name: str, value: Any) -> str:
    if value not in RESPONSES:
        raise fail(name, "one of " + ", ".join(map(repr, RESPONSES)), repr(value))
    return value


def _geometry(geometry: Any) -> dict[int, tuple[float, float]] | None:
    """A node -> (x, y) table from a mapping or an ``(n, 3)`` array of ``node, x, y``."""
    if geometry is None:
        return None
    if isinstance(geometry, Mapping):
        items = list(geometry.items())
    else:
        g = as_array("geometry", geometry, ndim=2)
        if g.shape[1] != 3:
            raise fail("geometry", "a mapping node -> (x, y) or rows (node, x, y)",
                       f"shape {g.shape}")
        items = [(row[0], row[1:]) for row in g]
    table = {}
    for node, xy in items:
        if not float(node).is_integer():
            raise fail("geometry", "integer node numbers", repr(node))
        table[int(node)] = tuple(as_array(f"geometry[{node}]", xy, shape=(2,)))
    return table


def _order(name: str, given: Any, found: Sequence[int]) -> list[int]:
    if given is None:
        return sorted(set(found))
    try:
        order = [int(n) for n in given]
    except (TypeError, ValueError):
        raise fail(name, "a sequence of node numbers", repr(given)) from None
    if not order or len(set(order)) != len(order):
        raise fail(name, "distinct node numbers", repr(given))
    missing = sorted(set(order) - set(found))
    if missing:
        raise fail(name, f"nodes present in the file {sorted(set(found))}", f"{missing}")
    return order


def _coordinates(nodes: Sequence[int] | None, table: dict | None, name: str,
                 path: Any) -> np.ndarray | None:
    if nodes is None or table is None:
        return None
    missing = [n for n in nodes if n not in table]
    if missing:
        raise fail("geometry", f"coordinates of every {name} node", f"none for nodes {missing} "
                   f"of {path}")
    return np.array([table[n] for n in nodes], dtype=float)


def _finish(path: Any, freq: np.ndarray, H: np.ndarray, variance: np.ndarray | None,
            *, omega: bool, stated: str | None, response: str | None, scale: float,
            out_nodes: list[int] | None, in_nodes: list[int] | None,
            table: dict | None, out_xy: Any = None, in_xy: Any = None) -> FrequencyResponse:
    """Units, response quantity and geometry -> a validated FrequencyResponse."""
    if response is not None and stated is not None and response != stated:
        raise fail("response", f"the quantity the file states ({stated!r}) or None",
                   f"{response!r} for {path}")
    quantity = response or stated or "displacement"
    f = np.asarray(freq, dtype=float) / (2 * np.pi) if omega else np.asarray(freq, dtype=float)
    H = np.asarray(H, dtype=complex) * scale
    p = RESPONSES[quantity]
    if variance is not None:
        variance = np.asarray(variance, dtype=float) * scale ** 2
    if p:
        jw = (2j * np.pi * f)[:, None, None] ** p
        H = H / jw
        if variance is not None:
            variance = variance / np.abs(jw) ** 2
    if out_nodes is not None and table is not None:
        out_xy = _coordinates(out_nodes, table, "output", path)
        in_xy = _coordinates(in_nodes, table, "input", path)
    try:
        return FrequencyResponse(f, H, output_xy=out_xy, input_xy=in_xy, variance=variance)
    except InputError as exc:
        raise fail("path", "FRF data", f"{path} whose {exc}") from None


def _assemble(path: Any, records: list[tuple[int, int, float, np.ndarray, np.ndarray,
                                             np.ndarray | None]],
              outputs: Any, inputs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                                  list[int], list[int]]:
    """Functions ``(out node, in node, sign, x, data, variance)`` -> one MIMO array."""
    if not records:
        raise fail("path", "at least one FRF (UFF dataset 58, function type 4, or CSV rows)",
                   f"none in {path}")
    x0 = records[0][3]
    for o, i, _, x, _, _ in records:
        if x.shape != x0.shape or not np.array_equal(x, x0):
            raise fail("path", "one frequency grid shared by every function",
                       f"a different grid for output node {o}, input node {i} in {path}")
    outs = _order("outputs", outputs, [r[0] for r in records])
    ins = _order("inputs", inputs, [r[1] for r in records])
    pos_o, pos_i = {n: k for k, n in enumerate(outs)}, {n: k for k, n in enumerate(ins)}
    H = np.full((x0.size, len(outs), len(ins)), np.nan, dtype=complex)
    has_var = all(r[5] is not None for r in records)
    V = np.full(H.shape, np.nan) if has_var else None
    seen: set[tuple[int, int]] = set()
    for o, i, sign, _, data, var in records:
        if o not in pos_o or i not in pos_i:
            continue
        if (o, i) in seen:
            raise fail("path", "one function per output/input pair",
                       f"output node {o}, input node {i} twice in {path}")
        seen.add((o, i))
        H[:, pos_o[o], pos_i[i]] = sign * data
        if V is not None:
            V[:, pos_o[o], pos_i[i]] = var
    missing = [(o, i) for o in outs for i in ins if (o, i) not in seen]
    if missing:
        raise fail("path", "a function for every output/input pair",
                   f"none for (output, input) nodes {missing[:5]}"
                   f"{' ...' if len(missing) > 5 else ''} in {path}")
    return x0, H, V, outs, ins


# ----------------------------------------------------------------------------- UFF
def _read_uff(p: Path, direction: int) -> tuple[list, dict, str | None, bool]:
    pyuff = _require("pyuff")
    with open(p, "rb") as fh:
        fh.seek(max(0, p.stat().st_size - 256))
        tail = fh.read().rstrip()
    # every UFF dataset ends with the delimiter "    -1" (a binary one right after its data);
    # pyuff silently drops an incomplete last dataset
    if tail and not tail.endswith(b"    -1"):
        raise fail("path", "a complete UFF/UNV file (each dataset closed by a -1 line)",
                   f"{str(p)!r}, which ends inside a dataset (truncated?)")
    try:
        sets = pyuff.UFF(str(p)).read_sets()
    except Exception as exc:  # pyuff raises bare Exception on unknown/damaged sets
        raise fail("path", "a UFF/UNV file", f"{str(p)!r}, which cannot be read "
                   f"({type(exc).__name__}: {exc})") from None
    sets = [sets] if isinstance(sets, dict) else list(sets)
    table: dict[int, tuple[float, float]] = {}
    records, stated, units = [], set(), set()
    for s in sets:
        if s.get("type") in (15, 2411):
            for n, x, y in zip(s["node_nums"], s["x"], s["y"], strict=True):
                table[int(n)] = (float(x), float(y))
        if s.get("type") != 58 or int(s.get("func_type", 0)) != 4:
            continue
        rd, fd = int(s["rsp_dir"]), int(s["ref_dir"])
        if abs(rd) != direction or abs(fd) != direction:
            continue
        code = int(s.get("ordinate_spec_data_type", 0))
        stated.add(UFF_RESPONSE.get(code))
        units.add(str(s.get("abscissa_axis_units_lab", "")).strip().lower())
        records.append((int(s["rsp_node"]), int(s["ref_node"]), float(np.sign(rd) * np.sign(fd)),
                        np.asarray(s["x"], dtype=float), np.asarray(s["data"], dtype=complex),
                        None))
    if len(stated) > 1:
        raise fail("path", "one response quantity for every function",
                   f"{sorted(map(str, stated))} in {p}")
    if len(units) > 1:
        raise fail("path", "one abscissa unit for every function", f"{sorted(units)} in {p}")
    omega = any("rad" in u for u in units)
    return records, table, next(iter(stated)) if stated else None, omega


def _write_uff(frf: FrequencyResponse, p: Path, H: np.ndarray, response: str,
               out_nodes: list[int], in_nodes: list[int], binary: bool) -> None:
    pyuff = _require("pyuff")
    tmp = p.with_name(p.name + ".part")
    if tmp.exists():
        tmp.unlink()
    sets = []
    if frf.output_xy is not None and frf.input_xy is not None:
        xy = {**dict(zip(out_nodes, map(tuple, frf.output_xy), strict=True)),
              **dict(zip(in_nodes, map(tuple, frf.input_xy), strict=True))}
        nodes = sorted(xy)
        # dataset 2411 stores coordinates in double precision (15 in single)
        sets.append(pyuff.prepare_2411(node_nums=nodes, def_cs=[0] * len(nodes),
                                       disp_cs=[0] * len(nodes), color=[0] * len(nodes),
                                       x=np.array([xy[n][0] for n in nodes], dtype=float),
                                       y=np.array([xy[n][1] for n in nodes], dtype=float),
                                       z=np.zeros(len(nodes))))
    for a, o in enumerate(out_nodes):
        for b, i in enumerate(in_nodes):
            sets.append(pyuff.prepare_58(
                binary=int(binary), func_type=4, rsp_node=o, rsp_dir=3, ref_node=i, ref_dir=3,
                data=H[:, a, b], x=frf.freq, abscissa_spacing=0, abscissa_spec_data_type=18,
                abscissa_axis_units_lab="Hz", ordinate_spec_data_type=_UFF_CODE[response],
                orddenom_spec_data_type=13, id1="spatial_hinf.write_frf",
                rsp_ent_name="output", ref_ent_name="input"))
    # pyuff re-scans the whole file after every dataset it appends (quadratic in their
    # number); a UFF file is a concatenation of datasets, so each is written to a file of
    # its own and the files are joined
    one = p.with_name(p.name + ".one")
    try:
        with open(tmp, "wb") as out:
            for ds in sets:
                if one.exists():
                    one.unlink()
                pyuff.UFF(str(one)).write_sets([ds], mode="add")
                out.write(one.read_bytes())
        os.replace(tmp, p)
    finally:
        for f in (tmp, one):
            if f.exists():
                f.unlink()


# ----------------------------------------------------------------------------- MAT
def _mat_string(v: Any) -> str:
    a = np.asarray(v)
    if a.dtype.kind in "US":
        return "".join(a.ravel().tolist()).strip()
    return "".join(chr(int(c)) for c in a.ravel()).strip()  # v7.3: uint16 characters


def _read_mat_vars(p: Path, fmt: str) -> dict[str, Any]:
    if fmt == "mat":
        import scipy.io

        try:
            return scipy.io.loadmat(p, squeeze_me=False)
        except NotImplementedError:  # scipy's message for v7.3 files
            fmt = "mat73"
        except READ_ERRORS as exc:
            raise fail("path", "a MATLAB .mat file", f"{str(p)!r}, which cannot be read "
                       f"({type(exc).__name__}: {exc})") from None
    h5py = _require("h5py")
    out: dict[str, Any] = {}
    try:
        with h5py.File(p, "r") as fh:
            for k, ds in fh.items():
                if not isinstance(ds, h5py.Dataset):
                    continue
                a = ds[()]
                cls = ds.attrs.get("MATLAB_class", b"double")
                cls = cls.decode() if isinstance(cls, bytes) else str(cls)
                if a.dtype.names and {"real", "imag"} <= set(a.dtype.names):
                    a = a["real"] + 1j * a["imag"]
                a = np.asarray(a)
                out[k] = a if cls == "char" else a.T  # MATLAB writes column-major
    except READ_ERRORS as exc:
        raise fail("path", "a MATLAB v7.3 (HDF5) .mat file", f"{str(p)!r}, which cannot be "
                   f"read ({type(exc).__name__}: {exc})") from None
    return out


def _read_mat(p: Path, fmt: str, layout: str, outputs: Any, inputs: Any,
              table: dict | None) -> dict[str, Any]:
    v = _read_mat_vars(p, fmt)
    if ("freq" in v) == ("omega" in v) or "H" not in v:
        raise fail("path", "a .mat file with H and exactly one of freq (Hz) or omega (rad/s)",
                   f"{p} with variables {sorted(k for k in v if not k.startswith('__'))}")
    omega = "omega" in v
    x = np.asarray(v["omega" if omega else "freq"]).ravel()
    H = np.asarray(v["H"])
    var = np.asarray(v["variance"], dtype=float) if "variance" in v else None

    def to_fio(a: np.ndarray, name: str) -> np.ndarray:
        # MATLAB drops trailing singleton dimensions: restore them
        a = a.reshape(a.shape + (1,) * (3 - a.ndim))
        if layout == "oif":
            a = np.moveaxis(a, 2, 0)
        if a.ndim != 3 or a.shape[0] != x.size:
            raise fail("path", f"{name} with {x.size} frequency lines in layout {layout!r}",
                       f"shape {np.asarray(v[name]).shape} in {p}")
        return a

    H = to_fio(H, "H")
    var = None if var is None else to_fio(var, "variance")
    nodes = {}
    for side, n in (("output", H.shape[1]), ("input", H.shape[2])):
        key = f"{side}_nodes"
        nodes[side] = (None if key not in v
                       else [int(k) for k in np.asarray(v[key]).ravel()])
        if nodes[side] is not None and len(nodes[side]) != n:
            raise fail("path", f"{n} {key}", f"{len(nodes[side])} in {p}")
    sel = {}
    for side, given in (("output", outputs), ("input", inputs)):
        ns = nodes[side]
        if given is None:
            continue
        if ns is None:
            raise fail(f"{side}s", f"None (the file {p} has no {side}_nodes)", repr(given))
        order = _order(f"{side}s", given, ns)
        sel[side] = [ns.index(k) for k in order]
        nodes[side] = order
    if "output" in sel:
        H = H[:, sel["output"]]
        var = None if var is None else var[:, sel["output"]]
    if "input" in sel:
        H = H[:, :, sel["input"]]
        var = None if var is None else var[:, :, sel["input"]]
    xy = {}
    for side in ("output", "input"):
        a = v.get(f"{side}_xy")
        if a is not None:
            a = np.asarray(a, dtype=float)
            a = a.T if a.ndim == 2 and a.shape[0] == 2 and a.shape[1] != 2 else a
            xy[side] = a[sel[side]] if side in sel else a
    stated = _mat_string(v["response"]) if "response" in v else None
    if stated is not None and stated not in RESPONSES:
        raise fail("path", "response one of " + ", ".join(map(repr, RESPONSES)),
                   f"{stated!r} in {p}")
    both = nodes["output"] is not None and nodes["input"] is not None
    return dict(freq=x, H=H, variance=var, omega=omega, stated=stated,
                out_nodes=nodes["output"] if both else None,
                in_nodes=nodes["input"] if both else None,
                out_xy=xy.get("output"), in_xy=xy.get("input"))


def _write_mat(p: Path, arrays: dict[str, Any], v73: bool) -> None:
    if not v73:
        import scipy.io

        atomic_write(p, lambda fh: scipy.io.savemat(fh, arrays, oned_as="column"))
        return
    h5py = _require("h5py")
    tmp = p.with_name(p.name + ".part")
    try:
        with h5py.File(tmp, "w", userblock_size=512) as fh:
            for k, a in arrays.items():
                if isinstance(a, str):
                    ds = fh.create_dataset(k, data=np.array([[ord(c)] for c in a], np.uint16))
                    ds.attrs["MATLAB_class"] = np.bytes_("char")
                    ds.attrs["MATLAB_int_decode"] = np.int32(2)
                    continue
                a = np.asarray(a)
                a = a[:, None] if a.ndim == 1 else a  # a MATLAB column vector
                if np.iscomplexobj(a):
                    c = np.empty(a.shape, dtype=[("real", "<f8"), ("imag", "<f8")])
                    c["real"], c["imag"] = a.real, a.imag
                    a = c
                ds = fh.create_dataset(k, data=a.T)  # MATLAB reads column-major
                ds.attrs["MATLAB_class"] = np.bytes_("double")
        # MATLAB's 128-byte header in the userblock: text, subsystem offset, version, endian
        text = b"MATLAB 7.3 MAT-file, Platform: spatial_hinf, HDF5 schema 1.00 ."
        head = text.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
        with open(tmp, "r+b") as fh:
            fh.write(head)
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()


# ----------------------------------------------------------------------------- CSV
def _read_csv(p: Path) -> tuple[list, dict, str | None, bool]:
    try:
        text = p.read_text()
    except READ_ERRORS as exc:
        raise fail("path", "a CSV text file", f"{str(p)!r}, which cannot be read "
                   f"({type(exc).__name__}: {exc})") from None
    table: dict[int, tuple[float, float]] = {}
    in_table: dict[int, tuple[float, float]] = {}
    stated = None
    rows = []
    for ln, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            w = s[1:].split()
            if w and w[0] == "response" and len(w) == 2:
                stated = _response(f"response (line {ln} of {p})", w[1])
            elif w and w[0] in ("output_xy", "input_xy") and len(w) == 4:
                try:
                    xy = (int(w[1]), float(w[2]), float(w[3]))
                except ValueError:
                    raise fail("path", f"'# {w[0]} <node> <x> <y>'", f"line {ln} of {p}: "
                               f"{s!r}") from None
                (table if w[0] == "output_xy" else in_table)[xy[0]] = xy[1:]
            continue
        rows.append((ln, s))
    if not rows:
        raise fail("path", "a CSV header row freq_hz,output,input,re,im[,variance]",
                   f"no data in {p}")
    head = [h.strip() for h in next(csv.reader([rows[0][1]]))]
    want = ["output", "input", "re", "im"]
    if len(head) not in (5, 6) or head[0] not in ("freq_hz", "omega_rad_s") \
            or head[1:5] != want or (len(head) == 6 and head[5] != "variance"):
        raise fail("path", "the CSV header freq_hz (or omega_rad_s),output,input,re,im"
                   "[,variance]", f"{','.join(head)!r} in {p}")
    omega, has_var = head[0] == "omega_rad_s", len(head) == 6
    funcs: dict[tuple[int, int], list] = {}
    for ln, s in rows[1:]:
        cells = next(csv.reader([s]))
        try:
            if len(cells) != len(head):
                raise ValueError(f"{len(cells)} columns")
            x, o, i, re, im = (float(cells[0]), int(cells[1]), int(cells[2]),
                               float(cells[3]), float(cells[4]))
            var = float(cells[5]) if has_var else None
        except ValueError as exc:
            raise fail("path", f"{len(head)} numeric columns per row", f"line {ln} of {p}: "
                       f"{s!r} ({exc})") from None
        funcs.setdefault((o, i), []).append((x, re + 1j * im, var))
    records = []
    for (o, i), pts in funcs.items():
        x = np.array([q[0] for q in pts])
        order = np.argsort(x, kind="stable")
        records.append((o, i, 1.0, x[order], np.array([q[1] for q in pts])[order],
                        np.array([q[2] for q in pts], dtype=float)[order] if has_var else None))
    for k, v in in_table.items():
        if k in table and table[k] != v:
            raise fail("path", "one position per node", f"node {k} at {table[k]} and {v} in {p}")
        table[k] = v
    return records, table, stated, omega


def _write_csv(frf: FrequencyResponse, p: Path, H: np.ndarray, response: str,
               out_nodes: list[int], in_nodes: list[int]) -> None:
    buf = _io.StringIO()
    buf.write("# FRF written by spatial_hinf.write_frf (layout: spatial_hinf.io)\n")
    buf.write(f"# response {response}\n")
    for side, nodes, xy in (("output_xy", out_nodes, frf.output_xy),
                            ("input_xy", in_nodes, frf.input_xy)):
        if xy is not None:
            for n, (x, y) in zip(nodes, xy, strict=True):
                buf.write(f"# {side} {n} {float(x)!r} {float(y)!r}\n")
    var = frf.variance is not None
    buf.write("freq_hz,output,input,re,im" + (",variance" if var else "") + "\n")
    V = None if not var else frf.variance * np.abs(_jw(frf.freq, response)) ** 2
    for a, o in enumerate(out_nodes):
        for b, i in enumerate(in_nodes):
            for k, f in enumerate(frf.freq):
                h = complex(H[k, a, b])
                # repr of a float is the shortest string that reads back to the same double
                line = f"{float(f)!r},{o},{i},{h.real!r},{h.imag!r}"
                buf.write(line + (f",{float(V[k, a, b])!r}\n" if var else "\n"))
    atomic_write(p, lambda fh: fh.write(buf.getvalue()), mode="w")


# ------------------------------------------------------------------------- public
def _jw(freq: np.ndarray, response: str) -> np.ndarray:
    return (2j * np.pi * np.asarray(freq))[:, None, None] ** RESPONSES[response]


def read_frf(path: str | os.PathLike, *, format: str | None = None, geometry: Any = None,
             response: str | None = None, scale: float = 1.0, outputs: Any = None,
             inputs: Any = None, direction: int = 3, layout: str = "fio") -> FrequencyResponse:
    """Read a measured MIMO FRF from a UFF/UNV, MATLAB or CSV file (module docstring).

    The result follows DESIGN.md section 2 (Hz, receptance ``(n_freq, n_out, n_in)``),
    the data that :func:`spatial_hinf.fit_modal` identifies (paper Sec. 3.2).

    Parameters
    ----------
    path : path-like
        The file.
    format : {"uff", "mat", "mat73", "csv"}, optional
        Default: from the suffix (``.uff``/``.unv``, ``.mat`` -- v7.3 recognised by its
        HDF5 signature --, ``.csv``).
    geometry : mapping or array_like, optional
        Node -> ``(x, y)`` in m, or rows ``(node, x, y)``; overrides the file's own
        geometry (UFF dataset 15/2411, CSV ``# output_xy`` lines, MAT nodes).
    response : {"displacement", "velocity", "acceleration"}, optional
        What the data measure (per unit force); converted to receptance. Default: what
        the file states, else displacement. Contradicting the file is refused.
    scale : float
        Factor applied to the data before conversion (e.g. 9.81 for g/N), non-zero.
    outputs, inputs : sequence of int, optional
        Node numbers to keep, in this order (default: every node, ascending).
    direction : int
        UFF: the direction code kept (1, 2, 3 = x, y, z; default 3, out of plane).
    layout : {"fio", "oif"}
        MAT: axis order of ``H`` (``"oif"`` is MATLAB ``frd``'s ``ResponseData``).

    Returns
    -------
    FrequencyResponse
        Frequencies in Hz (non-uniform grids kept), receptance in m/N, coordinates where
        the file or ``geometry`` gives them, ``variance`` where the file has one.

    Raises
    ------
    InputError
        On a missing, damaged or inconsistent file (the message names it), or bad options.
    """
    if not isinstance(path, (str, os.PathLike)) or str(path).strip() == "":
        raise fail("path", "a file name", repr(path))
    p = Path(path)
    if not p.is_file():
        raise fail("path", "an existing FRF file", f"no file {str(p)!r}")
    fmt = _format(p, format, reading=True)
    if response is not None:
        _response("response", response)
    s = float(scale) if isinstance(scale, (int, float, np.floating)) else scale
    if not isinstance(s, float) or not np.isfinite(s) or s == 0.0:
        raise fail("scale", "a finite non-zero factor", repr(scale))
    if direction not in (1, 2, 3) or isinstance(direction, bool):
        raise fail("direction", "1, 2 or 3 (x, y or z)", repr(direction))
    if layout not in _LAYOUTS:
        raise fail("layout", "'fio' (freq, out, in) or 'oif' (out, in, freq)", repr(layout))
    table = _geometry(geometry)
    if fmt in ("mat", "mat73"):
        d = _read_mat(p, fmt, layout, outputs, inputs, table)
        return _finish(p, d["freq"], d["H"], d["variance"], omega=d["omega"],
                       stated=d["stated"], response=response, scale=s,
                       out_nodes=d["out_nodes"], in_nodes=d["in_nodes"], table=table,
                       out_xy=d["out_xy"], in_xy=d["in_xy"])
    records, own, stated, omega = (_read_uff(p, direction) if fmt == "uff" else _read_csv(p))
    x, H, V, outs, ins = _assemble(p, records, outputs, inputs)
    return _finish(p, x, H, V, omega=omega, stated=stated, response=response, scale=s,
                   out_nodes=outs, in_nodes=ins,
                   table=table if table is not None else (own or None))


def write_frf(frf: FrequencyResponse, path: str | os.PathLike, *, format: str | None = None,
              response: str = "displacement", output_nodes: Sequence[int] | None = None,
              input_nodes: Sequence[int] | None = None, binary: bool = False) -> Path:
    """Write a FrequencyResponse as UFF/UNV dataset 58, MATLAB ``.mat`` or CSV.

    The layouts are those :func:`read_frf` reads (module docstring; DESIGN.md section 2
    for units and axis order), so every format round-trips.

    Parameters
    ----------
    frf : FrequencyResponse
        Receptance data (Hz).
    path : path-like
        Target file.
    format : {"uff", "mat", "mat73", "csv"}, optional
        Default from the suffix (``.mat`` is written as v5; ``"mat73"`` as HDF5).
    response : {"displacement", "velocity", "acceleration"}
        Quantity written: ``(j w)^p H`` (UFF ordinate type 8, 11 or 12).
    output_nodes, input_nodes : sequence of int, optional
        Node numbers (default ``1..n_out`` and ``1001..1000 + n_in``).
    binary : bool
        UFF only: binary dataset 58 (exact) instead of ASCII (six significant digits on
        the frequency axis).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        On a bad target, format, response or node list.
    """
    if not isinstance(frf, FrequencyResponse):
        raise fail("frf", "a FrequencyResponse", type(frf).__name__)
    p = output_path("path", path)
    fmt = _format(p, format, reading=False)
    response = _response("response", response)
    nodes = []
    for name, given, n, start in (("output_nodes", output_nodes, frf.n_outputs, 1),
                                  ("input_nodes", input_nodes, frf.n_inputs, 1001)):
        if given is None:
            nodes.append(list(range(start, start + n)))
            continue
        try:
            lst = [int(k) for k in given]
        except (TypeError, ValueError):
            raise fail(name, f"{n} integer node numbers", repr(given)) from None
        if len(lst) != n or len(set(lst)) != n or min(lst) < 1:
            raise fail(name, f"{n} distinct positive node numbers", repr(given))
        nodes.append(lst)
    out_nodes, in_nodes = nodes
    if (fmt in ("uff", "csv") and frf.output_xy is not None and frf.input_xy is not None
            and set(out_nodes) & set(in_nodes)):
        raise fail("input_nodes", "node numbers apart from output_nodes (one position per "
                   "node in the file's geometry)", sorted(set(out_nodes) & set(in_nodes)))
    H = frf.H * _jw(frf.freq, response)
    if fmt == "uff":
        _write_uff(frf, p, H, response, out_nodes, in_nodes, bool(binary))
    elif fmt == "csv":
        _write_csv(frf, p, H, response, out_nodes, in_nodes)
    else:
        arrays: dict[str, Any] = {"freq": frf.freq, "H": H, "response": response,
                                  "output_nodes": np.array(out_nodes, dtype=float),
                                  "input_nodes": np.array(in_nodes, dtype=float)}
        if frf.variance is not None:
            arrays["variance"] = frf.variance * np.abs(_jw(frf.freq, response)) ** 2
        for k in ("output_xy", "input_xy"):
            if getattr(frf, k) is not None:
                arrays[k] = getattr(frf, k)
        _write_mat(p, arrays, fmt == "mat73")
    return p

