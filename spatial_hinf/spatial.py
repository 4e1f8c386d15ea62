"""Spatial domains, quadrature, the spatial Gram matrix and the spatial norm (paper Sec. 4.1).

The weighted spatial :math:`\\ell_2`-norm of a spatial signal ``s(rho, k)`` on a
domain ``D`` (paper Sec. 4.1) is

.. math::

    \\|s\\|_{2(\\mathcal{D}_\\Lambda)} = \\sqrt{\\sum_k \\int_{\\mathcal{D}}
    s^\\top(\\rho, k) \\Lambda(\\rho) s(\\rho, k) \\, d\\rho},
    \\qquad \\Lambda(\\rho) = \\lambda(\\rho) I .

For a modal signal ``s(rho, k) = L(rho) e_eta(k)`` (eq. 3) the integral reduces to
``e_eta^T Upsilon e_eta`` with the spatial Gram matrix of eq. (6),

.. math::

    \\Upsilon = \\int_{\\mathcal{D}} \\mathcal{L}^\\top(\\rho)\\Lambda(\\rho)
    \\mathcal{L}(\\rho)\\, d\\rho = \\tilde{\\mathcal{L}}^\\top \\tilde{\\mathcal{L}},

so that ``||L e_eta||_{2(D_Lambda)} = ||Lt e_eta||_2`` (Lemma 1). This module
provides the domains ``D`` (:class:`Rectangle`, :class:`Disc`, :class:`Polygon`),
their quadrature rules, :func:`spatial_gram` (eq. 6), :func:`spatial_factor`
(the Cholesky factor of Lemma 1) and :func:`spatial_norm` (direct evaluation).

Quadrature rules (``rule=`` of ``Domain.quadrature``):

``"trapezoid"``
    The paper's 2-D trapezoidal scheme (Sec. 5.2). Tensor trapezoid on a
    rectangle; on a disc a polar trapezoid (trapezoid in the radius, periodic
    trapezoid in the angle), on a polygon a collapsed (Duffy) tensor trapezoid on
    each triangle of a triangulation. Second-order accurate for smooth integrands
    on every domain (no staircase boundary).
``"gauss"``
    Gauss-Legendre: tensor on a rectangle; Gauss-Legendre in the radius times the
    periodic trapezoid (spectrally accurate) in the angle on a disc; collapsed
    tensor Gauss-Legendre on each triangle of a polygon.
``"grid"``
    A uniform tensor trapezoid grid on the bounding box with the points outside
    the domain dropped. Simple, but only first-order accurate at a curved or
    slanted boundary (the boundary is resolved as a staircase); provided for
    comparison with a brute-force grid evaluation. Identical to ``"trapezoid"``
    on a rectangle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from ._validate import as_array, as_points, check_positive, fail, readonly
from .errors import RankDeficientError

__all__ = [
    "Rectangle",
    "Disc",
    "Polygon",
    "spatial_gram",
    "spatial_factor",
    "spatial_norm",
]

_RULES = ("trapezoid", "gauss", "grid")
_DEFAULT_N = {"trapezoid": 200, "gauss": 48, "grid": 200}

#: Most quadrature points per rule (``n_x * n_y``, per triangle for a polygon): the
#: points and weights alone take 24 bytes each (96 MB here), and the Gram matrix's error
#: stops decreasing long before (Gauss: 48 x 48 points is exact to rounding for the
#: benchmark's shapes).
MAX_QUAD_POINTS = 4_000_000


# --------------------------------------------------------------------- helpers
def _check_rule(rule: Any) -> str:
    if rule not in _RULES:
        raise fail("rule", "one of " + ", ".join(repr(r) for r in _RULES), repr(rule))
    return rule


def _check_n(n: Any, rule: str, name: str = "n", minimum: int = 2) -> tuple[int, int]:
    """Parse ``n`` (int or pair of int) into a pair of point counts."""
    if n is None:
        n = _DEFAULT_N[rule]
    pair = (n, n) if np.isscalar(n) else tuple(n)
    if len(pair) != 2:
        raise fail(name, "an int or a pair of ints", repr(n))
    out = []
    for v in pair:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < minimum:
            raise fail(name, f"integer point counts >= {minimum}", repr(n))
        out.append(int(v))
    if out[0] * out[1] > MAX_QUAD_POINTS:
        raise fail(name, f"at most MAX_QUAD_POINTS = {MAX_QUAD_POINTS} quadrature points "
                   "(n_x * n_y; each point costs one evaluation of every mode shape)",
                   f"{out[0]} x {out[1]} = {out[0] * out[1]}")
    return out[0], out[1]


def _trapezoid_1d(a: float, b: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.linspace(a, b, n)
    w = np.full(n, (b - a) / (n - 1))
    w[[0, -1]] *= 0.5
    return x, w


def _gauss_1d(a: float, b: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    t, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (b - a) * t + 0.5 * (a + b), 0.5 * (b - a) * w


def _rule_1d(rule: str, a: float, b: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    return _gauss_1d(a, b, n) if rule == "gauss" else _trapezoid_1d(a, b, n)


def _tensor(x: np.ndarray, wx: np.ndarray, y: np.ndarray, wy: np.ndarray):
    X, Y = np.meshgrid(x, y, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel()]), np.outer(wx, wy).ravel()


class Domain:
    """Mixin with the shared parts of every domain."""

    def bounds(self) -> tuple[float, float, float, float]:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def area(self) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def contains(self, xy: Any, *, tol: float | None = None) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def _size(self) -> float:
        x0, y0, x1, y1 = self.bounds()
        return max(x1 - x0, y1 - y0)

    def _grid(self, n: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        x0, y0, x1, y1 = self.bounds()
        pts, w = _tensor(*_trapezoid_1d(x0, x1, n[0]), *_trapezoid_1d(y0, y1, n[1]))
        keep = self.contains(pts)
        return pts[keep], w[keep]

    def check_inside(self, name: str, xy: Any, *, tol: float | None = None) -> np.ndarray:
        """Validate points and require them inside the domain (boundary included).

        Parameters
        ----------
        name : str
            Argument name used in the error message.
        xy : array_like, shape (n_points, 2)
            Points in metres.
        tol : float, optional
            Distance tolerance in metres (default ``1e-9`` times the domain size).

        Returns
        -------
        numpy.ndarray, shape (n_points, 2)

        Raises
        ------
        InputError
            If a point is not finite or lies outside the domain.
        """
        pts = as_points(name, xy)
        inside = self.contains(pts, tol=tol)
        if not np.all(inside):
            bad = pts[~inside]
            raise fail(name, f"points inside {self!r}",
                       f"{bad.shape[0]} of {pts.shape[0]} points outside, "
                       f"e.g. ({bad[0, 0]:.6g}, {bad[0, 1]:.6g})")
        return pts


# --------------------------------------------------------------------- domains
@dataclass(frozen=True)
class Rectangle(Domain):
    """Axis-aligned rectangle ``x0 <= x <= x1``, ``y0 <= y <= y1`` (metres).

    A domain ``D`` of the spatial norm (paper Sec. 4.1, eq. 6), e.g. the whole
    stage plate of paper Fig. 2. Constructed from four numbers, lower-left
    corner first: ``Rectangle(x0, y0, x1, y1)``.

    Parameters
    ----------
    x0, y0 : float
        Lower-left corner.
    x1, y1 : float
        Upper-right corner (``x1 > x0``, ``y1 > y0``).

    Raises
    ------
    InputError
        If a coordinate is not finite or the rectangle is empty.

    Examples
    --------
    The wafer-stage plate: ``Rectangle(0.0, 0.0, 0.46, 0.36)``.
    """

    x0: float
    y0: float
    x1: float
    y1: float

    def __post_init__(self) -> None:
        c = as_array("Rectangle", [self.x0, self.y0, self.x1, self.y1], shape=(4,))
        if not (c[2] > c[0] and c[3] > c[1]):
            raise fail("Rectangle", "x1 > x0 and y1 > y0 (lower-left, then upper-right)",
                       f"({c[0]}, {c[1]}, {c[2]}, {c[3]})")
        for k, v in zip(("x0", "y0", "x1", "y1"), c, strict=True):
            object.__setattr__(self, k, float(v))

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box ``(x0, y0, x1, y1)``."""
        return self.x0, self.y0, self.x1, self.y1

    @property
    def area(self) -> float:
        """Area in m^2."""
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def center(self) -> np.ndarray:
        """Centroid ``(x_c, y_c)``."""
        return np.array([0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1)])

    def contains(self, xy: Any, *, tol: float | None = None) -> np.ndarray:
        """Boolean mask of the points inside (boundary included, within ``tol`` metres)."""
        p = as_points("xy", xy)
        t = 1e-9 * self._size() if tol is None else float(tol)
        return ((p[:, 0] >= self.x0 - t) & (p[:, 0] <= self.x1 + t)
                & (p[:, 1] >= self.y0 - t) & (p[:, 1] <= self.y1 + t))

    def quadrature(self, rule: str = "gauss", n: int | tuple[int, int] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Quadrature points and weights on the rectangle.

        Parameters
        ----------
        rule : {"gauss", "trapezoid", "grid"}
            Tensor Gauss-Legendre or tensor trapezoid (``"grid"`` is the same
            as ``"trapezoid"`` here).
        n : int or (int, int), optional
            Points per direction ``(n_x, n_y)`` (default 48 for Gauss, 200 else).

        Returns
        -------
        points : numpy.ndarray, shape (N, 2)
        weights : numpy.ndarray, shape (N,)
            Positive weights summing to the area.

        Raises
        ------
        InputError
            On an unknown rule or invalid ``n``.
        """
        rule = _check_rule(rule)
        nx, ny = _check_n(n, rule, minimum=1 if rule == "gauss" else 2)
        return _tensor(*_rule_1d(rule, self.x0, self.x1, nx), *_rule_1d(rule, self.y0, self.y1, ny))


@dataclass(frozen=True)
class Disc(Domain):
    """Disc ``|rho - center| <= radius`` (metres), e.g. the wafer of paper Fig. 2.

    Parameters
    ----------
    center : array_like, shape (2,)
        Centre ``(x_c, y_c)``.
    radius : float
        Radius (positive).

    Raises
    ------
    InputError
        If the centre is not a finite pair or the radius is not positive.
    """

    center: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        c = as_array("center", self.center, shape=(2,))
        object.__setattr__(self, "center", (float(c[0]), float(c[1])))
        object.__setattr__(self, "radius", check_positive("radius", self.radius))

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box ``(x0, y0, x1, y1)``."""
        (cx, cy), r = self.center, self.radius
        return cx - r, cy - r, cx + r, cy + r

    @property
    def area(self) -> float:
        """Area ``pi r^2`` in m^2."""
        return np.pi * self.radius ** 2

    def contains(self, xy: Any, *, tol: float | None = None) -> np.ndarray:
        """Boolean mask of the points inside (boundary included, within ``tol`` metres)."""
        p = as_points("xy", xy)
        t = 1e-9 * self._size() if tol is None else float(tol)
        return np.hypot(p[:, 0] - self.center[0], p[:, 1] - self.center[1]) <= self.radius + t

    def quadrature(self, rule: str = "gauss", n: int | tuple[int, int] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Quadrature points and weights on the disc in polar coordinates.

        Parameters
        ----------
        rule : {"gauss", "trapezoid", "grid"}
            ``"gauss"``: Gauss-Legendre in the radius (weight ``r``) times the
            periodic trapezoid in the angle (exact for polynomials of degree
            ``< min(2 n_r - 1, n_theta)``). ``"trapezoid"``: trapezoid in the
            radius (second order) times the periodic trapezoid in the angle.
            ``"grid"``: masked bounding-box grid (first order at the boundary).
        n : int or (int, int), optional
            ``(n_r, n_theta)`` radial and angular points (``(n_x, n_y)`` for
            ``"grid"``); an int gives both (default 48 for Gauss, 200 else).

        Returns
        -------
        points : numpy.ndarray, shape (N, 2)
        weights : numpy.ndarray, shape (N,)

        Raises
        ------
        InputError
            On an unknown rule or invalid ``n``.
        """
        rule = _check_rule(rule)
        nr, nt = _check_n(n, rule, minimum=1 if rule == "gauss" else 2)
        if rule == "grid":
            return self._grid((nr, nt))
        r, wr = _rule_1d(rule, 0.0, self.radius, nr)
        wr = wr * r
        keep = r > 0  # the centre carries zero weight in polar coordinates
        r, wr = r[keep], wr[keep]
        th = 2 * np.pi * np.arange(nt) / nt
        R, T = np.meshgrid(r, th, indexing="ij")
        pts = np.column_stack([self.center[0] + (R * np.cos(T)).ravel(),
                               self.center[1] + (R * np.sin(T)).ravel()])
        return pts, np.outer(wr, np.full(nt, 2 * np.pi / nt)).ravel()


def _segments_cross(p: np.ndarray, q: np.ndarray, r: np.ndarray, s: np.ndarray) -> bool:
    """Whether the closed segments pq and rs intersect (proper or touching)."""
    def orient(a, b, c):
        return np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    o1, o2, o3, o4 = orient(p, q, r), orient(p, q, s), orient(r, s, p), orient(r, s, q)
    return bool(o1 * o2 <= 0 and o3 * o4 <= 0)


def _ear_clip(v: np.ndarray) -> np.ndarray:
    """Triangulate a simple counter-clockwise polygon by ear clipping (O(n^3), small n)."""
    idx = list(range(v.shape[0]))
    tris = []

    def cross(a, b, c):
        return (v[b, 0] - v[a, 0]) * (v[c, 1] - v[a, 1]) - (v[b, 1] - v[a, 1]) * (v[c, 0] - v[a, 0])

    guard = 0
    while len(idx) > 3:
        guard += 1
        if guard > 4 * v.shape[0] ** 2:  # hard cap: cannot happen for a simple polygon
            raise fail("vertices", "a simple polygon", "a polygon that cannot be triangulated")
        m = len(idx)
        for k in range(m):
            a, b, c = idx[k - 1], idx[k], idx[(k + 1) % m]
            if cross(a, b, c) <= 0:
                continue
            ear = True
            for j in idx:
                if j in (a, b, c):
                    continue
                if cross(a, b, j) >= 0 and cross(b, c, j) >= 0 and cross(c, a, j) >= 0:
                    ear = False
                    break
            if ear:
                tris.append((a, b, c))
                del idx[k]
                break
        else:
            raise fail("vertices", "a simple polygon", "a polygon that cannot be triangulated")
    tris.append(tuple(idx))
    return np.array(tris, dtype=int)


@dataclass(frozen=True, eq=False)
class Polygon(Domain):
    """Simple (non-self-intersecting) polygon, e.g. a region of the stage.

    A domain ``D`` of the spatial norm (paper Sec. 4.1, eq. 6) for any
    polygonal region of interest on the stage surface.

    Parameters
    ----------
    vertices : array_like, shape (n_v, 2)
        Vertices in metres, in either orientation, without repeating the first
        vertex (``n_v >= 3``). Stored counter-clockwise.

    Raises
    ------
    InputError
        If there are fewer than 3 finite vertices, the area is zero or edges
        intersect.

    Notes
    -----
    Quadrature triangulates the polygon by ear clipping and maps a tensor rule
    on the unit square onto each triangle (Duffy collapse).
    """

    vertices: np.ndarray

    def __post_init__(self) -> None:
        v = as_points("vertices", self.vertices)
        if v.shape[0] >= 2 and np.allclose(v[0], v[-1]):
            v = v[:-1]
        if v.shape[0] < 3:
            raise fail("vertices", "at least 3 distinct vertices", f"{v.shape[0]}")
        x, y = v[:, 0], v[:, 1]
        a2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
        size = float(np.ptp(v, axis=0).max())
        if abs(a2) <= 1e-12 * size ** 2:
            raise fail("vertices", "a polygon of non-zero area", "zero area")
        if a2 < 0:
            v = v[::-1].copy()
        nv = v.shape[0]
        for i in range(nv):
            for j in range(i + 1, nv):
                if j == i + 1 or (i == 0 and j == nv - 1):
                    continue
                if _segments_cross(v[i], v[(i + 1) % nv], v[j], v[(j + 1) % nv]):
                    raise fail("vertices", "a simple polygon (no crossing edges)",
                               f"edges {i} and {j} intersect")
        object.__setattr__(self, "vertices", readonly(np.ascontiguousarray(v)))
        object.__setattr__(self, "_triangles", readonly(_ear_clip(v)))

    def __repr__(self) -> str:
        return f"Polygon(vertices={self.vertices.tolist()})"

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box ``(x0, y0, x1, y1)``."""
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    @property
    def area(self) -> float:
        """Area in m^2 (shoelace formula)."""
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))

    def contains(self, xy: Any, *, tol: float | None = None) -> np.ndarray:
        """Boolean mask of the points inside (even-odd rule; within ``tol`` of an edge counts)."""
        p = as_points("xy", xy)
        t = 1e-9 * self._size() if tol is None else float(tol)
        v, w = self.vertices, np.roll(self.vertices, -1, axis=0)
        px, py = p[:, 0:1], p[:, 1:2]
        x0, y0, x1, y1 = v[:, 0], v[:, 1], w[:, 0], w[:, 1]
        cond = (y0 > py) != (y1 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        inside = (np.count_nonzero(cond & (px < xint), axis=1) % 2) == 1
        # distance to the edges for the boundary tolerance
        d = w - v
        L2 = np.maximum((d ** 2).sum(axis=1), 1e-300)
        s = np.clip(((px - x0) * d[:, 0] + (py - y0) * d[:, 1]) / L2, 0.0, 1.0)
        dist = np.hypot(px - (x0 + s * d[:, 0]), py - (y0 + s * d[:, 1])).min(axis=1)
        return inside | (dist <= t)

    def quadrature(self, rule: str = "gauss", n: int | tuple[int, int] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Quadrature points and weights on the polygon.

        Parameters
        ----------
        rule : {"gauss", "trapezoid", "grid"}
            Collapsed tensor Gauss-Legendre (``"gauss"``) or trapezoid
            (``"trapezoid"``, second order) on each triangle of an ear-clipping
            triangulation; ``"grid"``: masked bounding-box grid (first order).
        n : int or (int, int), optional
            Points per direction of the unit square mapped onto each triangle
            (``(n_x, n_y)`` of the bounding box for ``"grid"``); default 48 for
            Gauss, 200 else.

        Returns
        -------
        points : numpy.ndarray, shape (N, 2)
        weights : numpy.ndarray, shape (N,)

        Raises
        ------
        InputError
            On an unknown rule or invalid ``n``.
        """
        rule = _check_rule(rule)
        nu, nv = _check_n(n, rule, minimum=1 if rule == "gauss" else 2)
        if rule == "grid":
            return self._grid((nu, nv))
        u, wu = _rule_1d(rule, 0.0, 1.0, nu)
        s, ws = _rule_1d(rule, 0.0, 1.0, nv)
        keep = u > 0
        u, wu = u[keep], wu[keep]
        U, S = np.meshgrid(u, s, indexing="ij")
        W = np.outer(wu * u, ws).ravel()
        U, S = U.ravel(), S.ravel()
        pts, wts = [], []
        for ia, ib, ic in self._triangles:
            A, B, C = self.vertices[ia], self.vertices[ib], self.vertices[ic]
            jac = abs((B[0] - A[0]) * (C[1] - A[1]) - (B[1] - A[1]) * (C[0] - A[0]))
            pts.append(A + U[:, None] * (B - A) + (U * S)[:, None] * (C - B))
            wts.append(jac * W)
        return np.vstack(pts), np.concatenate(wts)


_DOMAIN_TYPES = (Rectangle, Disc, Polygon)


def check_domain(domain: Any) -> Domain:
    if not isinstance(domain, Domain):
        raise fail("domain", "a Rectangle, Disc or Polygon", type(domain).__name__)
    return domain


def _weight_values(weight: Any, pts: np.ndarray) -> np.ndarray:
    """Evaluate and validate the spatial weight lambda(rho) at the quadrature points."""
    if weight is None:
        return np.ones(pts.shape[0])
    if callable(weight):
        try:
            lam = np.asarray(weight(pts), dtype=float)
        except (TypeError, ValueError) as exc:
            raise fail("weight", "a callable returning real values", f"an error ({exc})") from None
        if lam.shape not in ((pts.shape[0],), (pts.shape[0], 1)):
            raise fail("weight", f"values of shape ({pts.shape[0]},) at the quadrature points",
                       f"shape {lam.shape}")
        lam = lam.reshape(-1)
    else:
        lam = np.full(pts.shape[0], check_positive("weight", weight))
    bad = ~np.isfinite(lam) | (lam <= 0)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise fail("weight", "finite positive values lambda(rho) > 0 on the domain",
                   f"{int(bad.sum())} invalid values, e.g. {lam[i]} at "
                   f"({pts[i, 0]:.6g}, {pts[i, 1]:.6g})")
    return lam


def _eval(name: str, f: Callable[[np.ndarray], Any], pts: np.ndarray) -> np.ndarray:
    if not callable(f):
        raise fail(name, "a callable xy -> values", type(f).__name__)
    vals = as_array(name, f(pts), ndim=(1, 2), finite=False)
    if vals.shape[0] != pts.shape[0]:
        raise fail(name, f"values with {pts.shape[0]} rows (one per point)",
                   f"shape {vals.shape}")
    if not np.all(np.isfinite(vals)):
        bad = int(vals.size - np.count_nonzero(np.isfinite(vals)))
        raise fail(name, "finite values on the domain", f"{bad} NaN/inf entries")
    return vals.reshape(pts.shape[0], -1)


_CHUNK = 65536  # quadrature points per evaluation call (bounds the memory of shapes(xy))


def _chunks(n: int) -> list[slice]:
    return [slice(i, min(i + _CHUNK, n)) for i in range(0, n, _CHUNK)]


# -------------------------------------------------------------- Gram and norm
def spatial_gram(shapes: Callable[[np.ndarray], np.ndarray], domain: Any, *,
                 weight: Callable[[np.ndarray], np.ndarray] | float | None = None,
                 quadrature: str = "gauss", n: int | tuple[int, int] | None = None
                 ) -> np.ndarray:
    """Spatial Gram matrix ``Upsilon`` of paper eq. (6).

    .. math::

        \\Upsilon = \\int_{\\mathcal{D}} \\mathcal{L}^\\top(\\rho)\\,\\lambda(\\rho)\\,
        \\mathcal{L}(\\rho)\\, d\\rho \\approx \\sum_q w_q \\lambda(\\rho_q)
        \\mathcal{L}(\\rho_q)^\\top \\mathcal{L}(\\rho_q).

    Parameters
    ----------
    shapes : callable
        ``shapes(xy) -> (N, n_m)``: the mode shapes ``L(rho)`` of eq. (3) at the
        points ``xy`` (N, 2), e.g. a :class:`spatial_hinf.shapes.ModeShapes` or
        ``lambda xy: ws.truth_shapes(xy, 9)``.
    domain : Rectangle, Disc or Polygon
        The integration domain ``D``.
    weight : callable or float, optional
        Positive spatial weight ``lambda(rho)`` (``Lambda = lambda I``), a callable
        ``xy -> (N,)`` or a positive constant; default 1 (the paper's choice).
    quadrature : {"gauss", "trapezoid", "grid"}
        Quadrature rule (see the module docstring); the paper uses ``"trapezoid"``.
    n : int or (int, int), optional
        Points per direction of the rule (see ``Domain.quadrature``).

    Returns
    -------
    numpy.ndarray, shape (n_m, n_m)
        Symmetric positive semi-definite ``Upsilon``.

    Raises
    ------
    InputError
        If ``domain`` is not a domain, ``shapes`` is not callable or returns
        values of the wrong shape or NaN/inf, or ``weight`` is non-positive or
        non-finite somewhere on the domain.
    """
    dom = check_domain(domain)
    pts, w = dom.quadrature(quadrature, n)
    G = None
    for sl in _chunks(pts.shape[0]):
        L = _eval("shapes", shapes, pts[sl])
        lam = _weight_values(weight, pts[sl])
        g = L.T @ ((w[sl] * lam)[:, None] * L)
        if G is not None and g.shape != G.shape:
            raise fail("shapes", f"{G.shape[0]} columns at every call", f"{g.shape[0]}")
        G = g if G is None else G + g
    return 0.5 * (G + G.T)


def spatial_factor(Upsilon: Any, *, rtol: float = 1e-10) -> np.ndarray:
    """Upper-triangular Cholesky factor ``Lt`` with ``Lt.T @ Lt = Upsilon`` (Lemma 1).

    Lemma 1 of the paper gives ``||L(rho) e_eta||_{2(D_Lambda)} = ||Lt e_eta||_2``
    and ``||T(rho)||_{2(D_Lambda),2} = ||Lt (I - G_eta K)||_inf`` for any factor
    with ``Lt^T Lt = Upsilon``. The paper calls its factor lower-triangular (its
    Cholesky convention ``Upsilon = L L^T`` read transposed); we return the
    *upper*-triangular ``Lt`` so that ``Lt.T @ Lt = Upsilon`` holds literally.
    Then ``e_tilde = Lt e_eta`` and the first modal error entries depend on the
    first modes only ("the upper triangular form" used in paper Sec. 5.2).

    Parameters
    ----------
    Upsilon : array_like, shape (n_m, n_m)
        Symmetric positive-definite spatial Gram matrix (eq. 6).
    rtol : float
        Rank tolerance: the matrix is declared rank deficient if the smallest
        eigenvalue of its unit-diagonal scaling ``D^-1/2 Upsilon D^-1/2`` is
        below ``rtol`` (scale invariant, so modes of very different size are
        treated alike).

    Returns
    -------
    numpy.ndarray, shape (n_m, n_m)
        Upper-triangular ``Lt`` with positive diagonal.

    Raises
    ------
    InputError
        If ``Upsilon`` is not a finite square symmetric matrix.
    RankDeficientError
        If ``Upsilon`` is not (numerically) positive definite; the message names
        the modes that vanish on ``D`` or are (near-)linear combinations of the
        others on ``D`` (the eigenvector of the smallest eigenvalue).
    """
    U = as_array("Upsilon", Upsilon, ndim=2)
    if U.shape[0] != U.shape[1] or U.shape[0] == 0:
        raise fail("Upsilon", "a non-empty square matrix", f"shape {U.shape}")
    scale = float(np.abs(U).max())
    if not np.allclose(U, U.T, rtol=1e-8, atol=1e-10 * scale):
        raise fail("Upsilon", "a symmetric matrix", "an asymmetric matrix")
    rtol = check_positive("rtol", rtol)
    U = 0.5 * (U + U.T)
    d = np.diag(U).copy()
    # a mode that vanishes on D has a zero diagonal entry up to rounding
    zero = np.flatnonzero(d <= 1e-24 * max(float(d.max()), 0.0))
    if zero.size:
        raise RankDeficientError(
            f"Upsilon: expected a positive-definite Gram matrix, found mode(s) "
            f"{zero.tolist()} (0-based) with zero (or negative) norm on the domain "
            "(identically zero there)")
    s = 1.0 / np.sqrt(d)
    C = s[:, None] * U * s[None, :]
    ev, V = np.linalg.eigh(C)
    if ev[0] < rtol:
        small = np.flatnonzero(ev < rtol)
        parts = []
        for k in small[:3]:
            v = V[:, k]
            idx = np.flatnonzero(np.abs(v) >= 1e-3 * np.abs(v).max())
            parts.append(f"modes {idx.tolist()} (eigenvalue {ev[k]:.3g})")
        raise RankDeficientError(
            "Upsilon: expected a positive-definite Gram matrix, found rank deficiency: "
            + "; ".join(parts) + " are (near-)linearly dependent on the domain "
            f"(smallest scaled eigenvalue {ev[0]:.3g} < rtol={rtol:.3g}; 0-based mode indices)")
    try:
        Lt = scipy.linalg.cholesky(U, lower=False)
    except np.linalg.LinAlgError as exc:  # pragma: no cover - caught by the eigen test
        raise RankDeficientError(f"Upsilon: expected a positive-definite matrix, found {exc}"
                                 ) from None
    return np.triu(Lt)


def spatial_norm(signal: Callable[[np.ndarray], np.ndarray], domain: Any, *,
                 weight: Callable[[np.ndarray], np.ndarray] | float | None = None,
                 quadrature: str = "gauss", n: int | tuple[int, int] | None = None
                 ) -> float:
    """Weighted spatial l2-norm ``||s||_{2(D_Lambda)}`` of a spatial signal (paper Sec. 4.1).

    .. math::

        \\|s\\|_{2(\\mathcal{D}_\\Lambda)} = \\sqrt{\\sum_k \\int_{\\mathcal{D}}
        s(\\rho, k)^2\\, \\lambda(\\rho)\\, d\\rho}

    evaluated directly by quadrature (no modal expansion), for a scalar field
    ``s`` (the surface deflection ``z`` or error ``e`` of the stage) sampled at
    ``n_time`` time instants.

    Parameters
    ----------
    signal : callable
        ``signal(xy) -> (N, n_time)`` (or ``(N,)`` for one time sample): the
        signal at the points ``xy`` (N, 2) for every time sample.
    domain : Rectangle, Disc or Polygon
        The domain ``D``.
    weight : callable or float, optional
        Positive spatial weight ``lambda(rho)`` (default 1).
    quadrature : {"gauss", "trapezoid", "grid"}
        Quadrature rule (see the module docstring).
    n : int or (int, int), optional
        Points per direction of the rule.

    Returns
    -------
    float
        The norm (finite, non-negative).

    Raises
    ------
    InputError
        If ``signal`` returns values of the wrong shape or NaN/inf, or ``weight``
        is invalid on the domain.

    Notes
    -----
    For ``s(rho, k) = L(rho) e_eta(k)`` this equals ``||Lt e_eta||_2`` with
    ``Lt = spatial_factor(spatial_gram(L, domain, weight=weight))`` (Lemma 1).
    """
    dom = check_domain(domain)
    pts, w = dom.quadrature(quadrature, n)
    total = 0.0
    for sl in _chunks(pts.shape[0]):
        s = _eval("signal", signal, pts[sl])
        lam = _weight_values(weight, pts[sl])
        total += float((w[sl] * lam) @ (s ** 2).sum(axis=1))
    return float(np.sqrt(max(total, 0.0)))
