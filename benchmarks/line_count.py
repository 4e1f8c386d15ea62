"""Line count of the H-infinity engine before and after a change (issue 14, criterion 5).

The engine is ``spatial_hinf/synthesis/`` plus the code it uses from elsewhere: before the
rebuild, the full-information solver, DARE, balancing and LTI helpers in
``feedforward.py`` (:data:`MOVED_IN`); after it, the neutral ``lti.py`` module below both.
Code that a later issue added as a new feature, not as part of the engine, is reported
in its own column and left out of the comparison (:data:`FEATURES`).

Every line is one of: docstring, comment, blank or code (what is left), so that a change in
the count can be read as a change in code or in documentation::

    python benchmarks/line_count.py --old 58d63fb --new HEAD
"""

from __future__ import annotations

import argparse
import ast
import io
import subprocess
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Functions of the old ``feedforward.py`` that moved into ``synthesis/`` or ``lti.py``.
MOVED_IN = {
    "spatial_hinf/feedforward.py": (
        "_inverse", "_dlsim", "_dc_gain", "_spectral_radius", "_dare",
        "_open_loop_cost_scale", "_x_psd", "_leading_markov", "_balance_system",
        "_FullInformation", "_loop_norm", "_p11_scale",
    ),
}

#: Features a later issue added (issue 17 part B: preview at linear cost), by file: the
#: whole file (``None``) or the named top-level functions and classes.
FEATURES: dict[str, tuple[str, ...] | None] = {
    "spatial_hinf/synthesis/preview.py": None,
    "spatial_hinf/synthesis/norms.py": (
        "_defective_tail", "_ripple_peak", "_band_storage", "_resolvent_banded",
        "_resolvent_banded_many",
    ),
    "spatial_hinf/lti.py": ("eigvals", "trailing_triangular"),
}

KINDS = ("code", "doc", "comment", "blank")


def _show(rev: str, path: str) -> str:
    return subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout


def _files(rev: str) -> list[str]:
    out = subprocess.run(["git", "ls-tree", "-r", "--name-only", rev, "spatial_hinf"],
                         cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return [f for f in out.split() if f.endswith(".py")
            and (f.startswith("spatial_hinf/synthesis/") or f == "spatial_hinf/lti.py")]


def classify(src: str) -> list[str]:
    """The kind of each line of ``src`` (:data:`KINDS`)."""
    lines = src.splitlines()
    kind = ["code"] * len(lines)
    for node in ast.walk(ast.parse(src)):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            for i in range(body[0].lineno - 1, body[0].end_lineno):
                kind[i] = "doc"
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT and lines[tok.start[0] - 1].strip().startswith("#"):
            kind[tok.start[0] - 1] = "comment"
    for i, line in enumerate(lines):
        if not line.strip() and kind[i] != "doc":
            kind[i] = "blank"
    return kind


def _spans(src: str, names: tuple[str, ...]) -> list[tuple[int, int]]:
    """Line ranges (0-based, end exclusive) of the named top-level definitions, with the
    comment block and decorators just above each."""
    lines = src.splitlines()
    spans = []
    for node in ast.parse(src).body:
        if getattr(node, "name", None) in names:
            start = min([node.lineno] + [d.lineno for d in node.decorator_list]) - 1
            while start > 0 and lines[start - 1].strip().startswith("#"):
                start -= 1
            spans.append((start, node.end_lineno))
    missing = set(names) - {n.name for n in ast.parse(src).body if hasattr(n, "name")}
    if missing:
        raise SystemExit(f"line_count: {sorted(missing)} not found")
    return spans


def _tally(kinds: list[str], keep: list[bool]) -> dict[str, int]:
    out = dict.fromkeys(KINDS, 0)
    for k, ok in zip(kinds, keep, strict=True):
        if ok:
            out[k] += 1
    return out


def count(rev: str) -> tuple[list[tuple[str, dict[str, int], int]], dict[str, int]]:
    """Per file: ``(path, engine counts, feature lines)``, and the engine's total."""
    rows = []
    sources = {f: (_show(rev, f), None) for f in _files(rev)}
    for f, names in MOVED_IN.items():
        try:
            sources[f] = (_show(rev, f), names)
        except subprocess.CalledProcessError:
            continue
    for f, (src, only) in sorted(sources.items()):
        kinds = classify(src)
        if only is not None:
            present = {n.name for n in ast.parse(src).body if hasattr(n, "name")}
            only = tuple(n for n in only if n in present)
            if not only:
                continue
            keep = [False] * len(kinds)
            for a, b in _spans(src, only):
                keep[a:b] = [True] * (b - a)
        else:
            keep = [True] * len(kinds)
        feature = FEATURES.get(f, ())
        if feature is None:
            dropped = list(keep)
            keep = [False] * len(kinds)
        else:
            dropped = [False] * len(kinds)
            present = {n.name for n in ast.parse(src).body if hasattr(n, "name")}
            for a, b in _spans(src, tuple(n for n in feature if n in present)):
                dropped[a:b] = keep[a:b]
                keep[a:b] = [False] * (b - a)
        rows.append((f if only is None else f"{f} (moved in: {len(only)} definitions)",
                     _tally(kinds, keep), sum(dropped)))
    total = {k: sum(r[1][k] for r in rows) for k in KINDS}
    return rows, total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="58d63fb", help="commit before the change")
    ap.add_argument("--new", default="HEAD", help="commit after the change")
    args = ap.parse_args()
    totals = {}
    for label, rev in (("before", args.old), ("after", args.new)):
        rows, total = count(rev)
        totals[label] = total
        print(f"\n{label}: {rev}")
        print(f"  {'file':<62} {'lines':>6} " + " ".join(f"{k:>7}" for k in KINDS)
              + f" {'feature':>8}")
        for f, c, feat in rows:
            print(f"  {f:<62} {sum(c.values()):>6} " + " ".join(f"{c[k]:>7}" for k in KINDS)
                  + f" {feat:>8}")
        print(f"  {'engine total':<62} {sum(total.values()):>6} "
              + " ".join(f"{total[k]:>7}" for k in KINDS))
    b, a = totals["before"], totals["after"]
    print("\nchange, after / before - 1:")
    for k in ("lines", *KINDS):
        nb = sum(b.values()) if k == "lines" else b[k]
        na = sum(a.values()) if k == "lines" else a[k]
        print(f"  {k:<8} {nb:>6} -> {na:>6}  {100.0 * (na / nb - 1.0):+6.1f} %")


if __name__ == "__main__":
    main()
