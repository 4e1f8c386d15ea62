"""Documentation is part of the product: tutorials run, docstrings are complete (issue 8).

(a) Every tutorial ``docs/tutorials/plot_*.py`` runs. The default run uses the
    reduced variant (``SPATIAL_HINF_FAST=1``); the full variants, as executed by
    the Sphinx build, are marked ``slow``. A tutorial whose ``spatial_hinf``
    module has not landed yet is skipped with the reason ``needs <module>``; a
    module that exists but lacks an imported name is a failure (the API changed).
(b) Every public function and class -- the names in ``spatial_hinf.__all__``
    and the public names of ``spatial_hinf.synthesis``, ``.plate``,
    ``.wafer_stage``, ``.sweep`` and ``.simulation`` when they exist -- has a
    numpydoc docstring with a summary, ``Parameters`` (if it takes any, naming
    every parameter), ``Returns`` (functions), ``Raises`` (where its body
    raises) and a citation of the paper or a reference (``eq.``, ``Sec.``,
    ``Lemma``, ``Fig.``, an author-year reference or a ``References`` section).
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import re
import runpy
import textwrap
import time
import warnings
from pathlib import Path

import pytest

import spatial_hinf

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
TUTORIALS = sorted((DOCS / "tutorials").glob("plot_*.py"))

# ----------------------------------------------------------------- (a) tutorials


def _missing_module(script: Path) -> str | None:
    """The first ``spatial_hinf`` module a tutorial imports that does not exist yet."""
    tree = ast.parse(script.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        mods: list[str] = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            mods = [node.module]
        elif isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        for mod in mods:
            if mod.split(".")[0] != "spatial_hinf":
                continue
            try:
                importlib.import_module(mod)
            except ModuleNotFoundError as exc:
                if exc.name and exc.name.startswith("spatial_hinf"):
                    return exc.name
                raise
    return None


def _run_tutorial(script: Path, fast: bool, monkeypatch: pytest.MonkeyPatch,
                  tmp_path: Path) -> float:
    missing = _missing_module(script)
    if missing:
        pytest.skip(f"needs {missing}")
    plt = pytest.importorskip("matplotlib.pyplot")
    plt.switch_backend("Agg")
    monkeypatch.setenv("SPATIAL_HINF_FAST", "1" if fast else "0")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(tmp_path)  # tutorials may write files: keep the checkout clean
    monkeypatch.setattr(plt, "show", lambda *a, **k: None)
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # e.g. Agg "cannot show"
            runpy.run_path(str(script), run_name="__main__")
        n_fig = len(plt.get_fignums())
    finally:
        plt.close("all")
    assert n_fig >= 1, f"{script.name} drew no figure (sphinx-gallery shows none)"
    return time.perf_counter() - t0


def test_five_tutorials_exist_and_honour_fast_mode():
    assert len(TUTORIALS) >= 5, [t.name for t in TUTORIALS]
    for t in TUTORIALS:
        text = t.read_text(encoding="utf-8")
        assert "SPATIAL_HINF_FAST" in text, f"{t.name} ignores SPATIAL_HINF_FAST"
        doc = ast.get_docstring(ast.parse(text))
        assert doc and "\n===" in doc, f"{t.name}: sphinx-gallery needs a titled docstring"


@pytest.mark.parametrize("script", TUTORIALS, ids=lambda p: p.stem)
def test_tutorial_fast(script, monkeypatch, tmp_path):
    elapsed = _run_tutorial(script, True, monkeypatch, tmp_path)
    print(f"{script.name} (fast): {elapsed:.1f} s")


@pytest.mark.slow
@pytest.mark.parametrize("script", TUTORIALS, ids=lambda p: p.stem)
def test_tutorial_full(script, monkeypatch, tmp_path):
    elapsed = _run_tutorial(script, False, monkeypatch, tmp_path)
    print(f"{script.name} (full): {elapsed:.1f} s")


def _documented_objects() -> set[int]:
    """ids of the objects the autosummary tables of docs/api.rst document."""
    text = (DOCS / "api.rst").read_text(encoding="utf-8")
    ids: set[int] = set()
    entries = re.findall(r"^ {3}([A-Za-z_][\w.]*)\s*$", text, re.M)
    entries += re.findall(r"^\.\. automodule:: ([\w.]+)", text, re.M)
    for entry in entries:
        path = entry if entry.startswith("spatial_hinf") else f"spatial_hinf.{entry}"
        mod, _, attr = path.rpartition(".")
        # a module entry and an attribute of the same name (``spatial_hinf.sweep`` is
        # both the module and, re-exported, the function): record whatever resolves
        try:
            ids.add(id(importlib.import_module(path)))
        except ImportError:
            pass
        try:
            ids.add(id(getattr(importlib.import_module(mod), attr)))
        except (ImportError, AttributeError):
            pass
    return ids


def test_api_reference_lists_every_public_name():
    documented = _documented_objects()
    missing = [name for name in spatial_hinf.__all__
               if not name.startswith("__") and id(getattr(spatial_hinf, name)) not in documented]
    assert not missing, f"docs/api.rst does not document spatial_hinf.{missing}"
    # and every public submodule has its page
    for mod in ("modal", "identification", "shapes", "spatial", "synthesis", "plant",
                "feedforward", "simulation", "sweep", "plate", "wafer_stage"):
        try:
            m = importlib.import_module(f"spatial_hinf.{mod}")
        except ModuleNotFoundError:
            continue
        assert id(m) in documented, f"docs/api.rst has no module page for spatial_hinf.{mod}"


# ---------------------------------------------------------------- (b) docstrings

EXTRA_MODULES = ("spatial_hinf.synthesis", "spatial_hinf.plate", "spatial_hinf.wafer_stage",
                 "spatial_hinf.sweep", "spatial_hinf.simulation", "spatial_hinf.plant",
                 "spatial_hinf.feedforward", "spatial_hinf.identification",
                 "spatial_hinf.shapes", "spatial_hinf.spatial", "spatial_hinf.modal",
                 "spatial_hinf.plotting", "spatial_hinf.errors", "spatial_hinf.limits",
                 "spatial_hinf.trajectory")

#: A citation of the paper or of a reference.
CITATION = re.compile(
    r"\beqs?\.|\bequations?\s*\(?\d|\bSec(tion|s)?\.?\s*\d|\bLemma\b|\bFig(ure|s)?\.?\s*\d"
    r"|\bTheorem\b|\bAppendix\b|\bet al\.?"
    r"|\b[A-Z][A-Za-z-]+(?:\s*(?:&|and|,)\s*[A-Z][A-Za-z-]+)*,?\s*\(?(?:19|20)\d\d\)?"
    r"|\bDESIGN(?:\.md)? section")

#: Known violations in code owned by others (issue 8 reports them; remove an entry
#: once its docstring is fixed -- the test warns about entries that are fixed).
KNOWN_VIOLATIONS: dict[str, str] = {}


def _public_objects() -> dict[str, object]:
    objs: dict[str, object] = {}
    for name in spatial_hinf.__all__:
        if not name.startswith("_"):
            objs[f"spatial_hinf.{name}"] = getattr(spatial_hinf, name)
    for modname in EXTRA_MODULES:
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                continue
            raise
        names = getattr(mod, "__all__", None)
        if names is None:
            names = [n for n, v in vars(mod).items() if not n.startswith("_")
                     and getattr(v, "__module__", None) == mod.__name__]
        for n in names:
            obj = getattr(mod, n)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                objs[f"{modname}.{n}"] = obj
    # one entry per object, keyed by where it is defined (the same class may be
    # exported twice, and the key must not change when it is re-exported)
    out: dict[str, object] = {}
    for obj in objs.values():
        if inspect.isclass(obj) or inspect.isfunction(obj):
            out[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return out


def _named_params(obj) -> list[str]:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    return [p.name for p in sig.parameters.values()
            if p.name not in ("self", "cls")
            and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def _documented(section) -> set[str]:
    names: set[str] = set()
    for p in section:
        for n in re.split(r"\s*,\s*", p.name):
            names.add(n.strip().lstrip("*"))
    return names


def _raises(obj) -> bool:
    """Whether the function (or the class's __init__/__post_init__) has a ``raise``."""
    targets = [obj]
    if inspect.isclass(obj):
        targets = [vars(obj)[m] for m in ("__init__", "__post_init__", "__new__")
                   if m in vars(obj)]
    for t in targets:
        try:
            src = textwrap.dedent(inspect.getsource(t))
        except (OSError, TypeError):
            continue
        tree = ast.parse(src)
        body = tree.body[0] if tree.body else tree
        for node in ast.walk(body):
            if isinstance(node, ast.Raise):
                return True
            # the shared validation helpers raise InputError on bad arguments
            if isinstance(node, ast.Call):
                f = node.func
                name = f.id if isinstance(f, ast.Name) else getattr(f, "attr", "")
                if name in _RAISING_HELPERS:
                    return True
    return False


#: Helpers of ``spatial_hinf._validate`` that raise :class:`InputError`.
_RAISING_HELPERS = {"as_array", "as_points", "check_positive"}


def _violations(key: str, obj) -> list[str]:
    from numpydoc.docscrape import ClassDoc, FunctionDoc

    doc = inspect.getdoc(obj)
    if not doc or obj.__doc__ is None:
        return ["no docstring"]
    if inspect.isclass(obj) and obj.__doc__ == getattr(obj.__mro__[1], "__doc__", None):
        return ["no docstring of its own"]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            parsed = ClassDoc(obj) if inspect.isclass(obj) else FunctionDoc(obj)
    except Exception as exc:  # noqa: BLE001 - a docstring numpydoc cannot parse is a violation
        return [f"numpydoc cannot parse it ({type(exc).__name__}: {exc})"]
    problems = []
    if not parsed["Summary"]:
        problems.append("no summary line")
    is_exception = inspect.isclass(obj) and issubclass(obj, BaseException)
    params = [] if is_exception else _named_params(obj)
    if params:
        section = parsed["Parameters"]
        if not section and dataclasses.is_dataclass(obj):
            # a (result) dataclass may document its fields as Attributes instead
            section = parsed["Attributes"]
        if not section:
            problems.append(f"no Parameters section (takes {params})")
        else:
            undocumented = [p for p in params if p not in _documented(section)]
            if undocumented:
                problems.append(f"Parameters section misses {undocumented}")
    if inspect.isfunction(obj):
        ret = inspect.signature(obj).return_annotation
        if ret not in (None, "None") and not parsed["Returns"] and not parsed["Yields"]:
            problems.append("no Returns section")
    if not is_exception and _raises(obj) and not parsed["Raises"]:
        problems.append("raises but has no Raises section")
    if not is_exception and not (CITATION.search(doc) or parsed["References"]):
        problems.append("cites no paper equation/section or reference")
    return problems


def test_public_docstrings_numpydoc_complete():
    pytest.importorskip("numpydoc")
    objs = _public_objects()
    assert len(objs) >= 10
    found = {k: v for k, obj in objs.items() if (v := _violations(k, obj))}
    new = {k: v for k, v in found.items() if k not in KNOWN_VIOLATIONS}
    fixed = sorted(k for k in KNOWN_VIOLATIONS if k in objs and k not in found)
    lines = [f"  {k}: {'; '.join(v)}" for k, v in sorted(new.items())]
    assert not new, "docstring violations:\n" + "\n".join(lines)
    if fixed:
        warnings.warn(f"fixed, remove from KNOWN_VIOLATIONS in tests/test_docs.py: {fixed}",
                      stacklevel=1)


def test_docstring_checker_catches_violations():
    """The checker itself: a bare function fails every rule, a good one passes."""
    def bad(x, y=1):
        """Do something."""
        raise ValueError(x)

    def good(x: float) -> float:
        """Square a number (paper eq. 6).

        Parameters
        ----------
        x : float
            The number.

        Returns
        -------
        float

        Raises
        ------
        ValueError
            Never, really.
        """
        if x != x:
            raise ValueError("nan")
        return x * x

    v = _violations("bad", bad)
    assert any("Parameters" in p for p in v) and any("Returns" in p for p in v)
    assert any("Raises" in p for p in v) and any("cites" in p for p in v)
    assert _violations("good", good) == []
