"""Sphinx configuration of the spatial_hinf documentation.

Build with ``make docs`` (``python -m sphinx -W --keep-going -b html docs docs/_build/html``).
The tutorials in ``docs/tutorials/plot_*.py`` are executed by sphinx-gallery at
every build; set ``SPATIAL_HINF_FAST=1`` for a quick (reduced) build.
No extension needs the network (intersphinx is deliberately off).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
import matplotlib  # noqa: E402

matplotlib.use("Agg")

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # the checkout, in case the package is not installed

import spatial_hinf  # noqa: E402

# -- project -----------------------------------------------------------------
# the strategy table and an attempts table of a real plant, rendered from the code
_GEN = HERE / "_generated"
_GEN.mkdir(exist_ok=True)


def _render_engine_tables() -> None:
    import control

    from spatial_hinf.synthesis import hinfsyn
    from spatial_hinf.synthesis.strategies import strategy_table

    (_GEN / "strategies.txt").write_text(strategy_table() + "\n")
    s = control.tf("s")
    ws = ((s / 2 ** 0.5 + 2) / (s + 1e-4)) ** 2
    P = control.ss(control.augw(10 / ((s + 1) * (0.1 * s + 1)), ws, control.tf(0.2, 1)))
    lines = [hinfsyn(P, 1, 1, method=m).report() for m in ("riccati", "lmi")]
    (_GEN / "attempts.txt").write_text("\n\n".join(lines) + "\n")


_render_engine_tables()

project = "spatial_hinf"
author = "spatial_hinf developers"
copyright = "2026, spatial_hinf developers"
release = spatial_hinf.__version__
version = ".".join(release.split(".")[:2])

# -- extensions --------------------------------------------------------------
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

autosummary_generate = True

# Summaries in the API tables are first sentences; do not cut them at the
# abbreviations every docstring here uses to cite the paper ("eq. (9)", "Sec. 4.2").
import sphinx.ext.autosummary as _autosummary  # noqa: E402

_autosummary.WELL_KNOWN_ABBREVIATIONS = tuple(_autosummary.WELL_KNOWN_ABBREVIATIONS) + (
    "eq.", "eqs.", "Eq.", "Sec.", "Secs.", "Fig.", "Figs.", "Ref.", "cf.", "approx.")
autosummary_imported_members = False
autodoc_default_options: dict[str, object] = {}
autodoc_typehints = "none"  # numpydoc sections carry the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = False
numpydoc_xref_param_type = False

exclude_patterns = ["_build", "**.ipynb_checkpoints", "tutorials/GALLERY_HEADER.rst"]
templates_path = ["_templates"]
default_role = "py:obj"
nitpicky = False

# -- sphinx-gallery: execute every tutorial ------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": "tutorials",
    "gallery_dirs": "auto_tutorials",
    "filename_pattern": r"/plot_",          # execute all tutorials
    "ignore_pattern": r"__init__\.py|/_",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "write_computation_times": False,       # no sg_execution_times.rst in the source tree
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "capture_repr": ("_repr_html_", "__repr__"),
    "show_memory": False,
    "plot_gallery": "True",
}

# -- HTML ----------------------------------------------------------------------
try:
    import pydata_sphinx_theme  # noqa: F401

    html_theme = "pydata_sphinx_theme"
    html_theme_options = {
        "show_prev_next": True,
        "navigation_with_keys": False,
        "secondary_sidebar_items": ["page-toc"],
    }
except ImportError:  # the docs extra is optional: fall back to the builtin theme
    html_theme = "alabaster"
    html_theme_options = {}
html_title = f"spatial_hinf {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
