"""Plot completed mode shapes over the stage (paper Fig. 9). Needs matplotlib (optional)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ._validate import as_points, fail
from .spatial import Disc, Polygon, Rectangle, check_domain

__all__ = ["plot_mode_shapes"]


def _matplotlib():
    try:
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle
        from matplotlib.patches import Polygon as MplPolygon
    except ImportError as exc:  # pragma: no cover - exercised only without matplotlib
        raise ImportError("plotting mode shapes needs matplotlib: "
                          "pip install spatial-hinf[plot]") from exc
    return Figure, Circle, MplPolygon


def _outline(ax: Any, dom: Any, Circle: Any, MplPolygon: Any, **kw: Any) -> None:
    if isinstance(dom, Disc):
        ax.add_patch(Circle(dom.center, dom.radius, fill=False, **kw))
    elif isinstance(dom, Rectangle):
        ax.add_patch(MplPolygon([[dom.x0, dom.y0], [dom.x1, dom.y0], [dom.x1, dom.y1],
                                 [dom.x0, dom.y1]], closed=True, fill=False, **kw))
    elif isinstance(dom, Polygon):
        ax.add_patch(MplPolygon(dom.vertices, closed=True, fill=False, **kw))


def plot_mode_shapes(shapes: Callable[[np.ndarray], np.ndarray],
                     modes: Sequence[int] | None = None, *, domain: Any = None,
                     wafer: Any = None, sensor_xy: Any = None, n: int = 121,
                     ncols: int = 3, cmap: str = "RdBu_r", fig: Any = None):
    """Completed mode surfaces over the stage, as in paper Fig. 9.

    Each panel shows one mode ``L_j(rho)`` (eq. 3) as a colour map with contour
    lines over the plate, the nodal line (zero contour) in black, the wafer
    outline and the sensor positions ``rho_hat`` of eq. (4).

    Parameters
    ----------
    shapes : ModeShapes or callable
        ``shapes(xy) -> (N, n_m)``.
    modes : sequence of int, optional
        0-based mode indices to plot (default: all flexible modes of a
        :class:`~spatial_hinf.shapes.ModeShapes`, else all modes).
    domain : Rectangle, Disc or Polygon, optional
        Plot region (default ``shapes.domain``); points outside are blank.
    wafer : Rectangle, Disc or Polygon, optional
        A region to outline, e.g. ``WaferStage().wafer``.
    sensor_xy : array_like, shape (n_s, 2), optional
        Sensor positions to mark (default ``shapes.sensor_xy`` if present).
    n : int
        Grid points per direction.
    ncols : int
        Panels per row.
    cmap : str
        Matplotlib colour map.
    fig : matplotlib.figure.Figure, optional
        Figure to draw into (default: a new ``Figure``, no pyplot state).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ImportError
        If matplotlib is missing (``pip install spatial-hinf[plot]``).
    InputError
        If no domain is known, or ``modes`` or ``n`` is invalid.
    """
    Figure, Circle, MplPolygon = _matplotlib()
    dom = getattr(shapes, "domain", None) if domain is None else domain
    if dom is None:
        raise fail("domain", "a Rectangle, Disc or Polygon to plot over", "None")
    dom = check_domain(dom)
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise fail("n", "an integer >= 2", repr(n))
    x0, y0, x1, y1 = dom.bounds()
    X, Y = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n), indexing="xy")
    pts = np.column_stack([X.ravel(), Y.ravel()])
    inside = dom.contains(pts)
    vals = np.full((pts.shape[0],), np.nan)
    Lin = np.asarray(shapes(pts[inside]), dtype=float)
    n_m = Lin.shape[1]
    if modes is None:
        modes = list(range(int(getattr(shapes, "n_rigid", 0)), n_m)) or list(range(n_m))
    modes = [int(m) for m in modes]
    if not modes or any(not 0 <= m < n_m for m in modes):
        raise fail("modes", f"non-empty 0-based indices in [0, {n_m})", modes)
    if sensor_xy is None:
        sensor_xy = getattr(shapes, "sensor_xy", None)
    sxy = None if sensor_xy is None else as_points("sensor_xy", sensor_xy)
    report = getattr(shapes, "report", ())
    n_rigid = int(getattr(shapes, "n_rigid", 0))

    ncols = max(1, min(int(ncols), len(modes)))
    nrows = int(np.ceil(len(modes) / ncols))
    if fig is None:
        fig = Figure(figsize=(4.2 * ncols, 3.4 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for k, ax in enumerate(axes.ravel()):
        if k >= len(modes):
            ax.set_visible(False)
            continue
        j = modes[k]
        vals[:] = np.nan
        vals[inside] = Lin[:, j]
        Z = vals.reshape(X.shape)
        vmax = float(np.nanmax(np.abs(Z))) or 1.0
        mesh = ax.pcolormesh(X, Y, Z, cmap=cmap, vmin=-vmax, vmax=vmax, shading="auto")
        if np.nanmax(Z) > 0 > np.nanmin(Z):
            ax.contour(X, Y, Z, levels=[0.0], colors="k", linewidths=1.0)
        ax.contour(X, Y, Z, levels=9, colors="0.3", linewidths=0.4)
        _outline(ax, dom, Circle, MplPolygon, edgecolor="k", linewidth=1.0)
        if wafer is not None:
            _outline(ax, check_domain(wafer), Circle, MplPolygon, edgecolor="tab:green",
                     linewidth=1.5, linestyle="--", label="wafer")
        if sxy is not None:
            ax.plot(sxy[:, 0], sxy[:, 1], "k.", markersize=4, label="sensors")
        label = f"mode {j}"
        if j >= n_rigid and n_rigid:
            label += f" (flexible {j - n_rigid + 1})"
        if j < len(report):
            label += f", {report[j].method}"
        ax.set_title(label)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        cb = fig.colorbar(mesh, ax=ax, shrink=0.85)
        cb.set_label(f"$L_{{{j}}}(\\rho)$ [model units]")
    return fig
