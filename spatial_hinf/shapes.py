"""Mode-shape completion, identification step I2 (paper Sec. 3.2).

Step I1 identifies the sampled mode shapes ``L_hat`` of eq. (4): column ``j``
holds mode ``j`` at the sensors ``rho_hat_i``. Step I2 turns every column into a
function on the stage surface so that ``z(rho, t) = L(rho) eta(t)`` (eq. 3) can
be evaluated anywhere, e.g. to build the spatial Gram matrix of eq. (6).

Two regressions are offered, as in the paper:

``"tps"``
    Smoothed thin-plate spline (Wahba & Wendelberger 1980)
    ``f(rho) = a0 + a1 x + a2 y + sum_j c_j phi(|rho - rho_j|)``,
    ``phi(r) = r^2 log r``, minimising
    ``(1/n) sum_i (f_i - f(rho_i))^2 + lambda J(f)``, with the smoothing
    ``lambda`` per mode by generalised cross-validation (GCV). GCV is computed
    from a QR factorisation ``[1 x y] = [Q1 Q2] R`` and one eigendecomposition
    ``Q2^T K Q2 = U diag(e) U^T`` of the projected kernel, shared by all modes;
    for ``p = n lambda`` the influence matrix ``A(p)`` satisfies
    ``I - A = p Q2 U (diag(e) + p I)^{-1} U^T Q2^T``, so that
    ``GCV(p) = n ||(I - A) f||^2 / tr(I - A)^2`` is a cheap scalar function,
    minimised over a log-spaced grid and refined by a bounded scalar search.
    GCV has a known failure mode: with small probability it picks
    (near-)interpolation of noisy data (measured here: 1-3 % of random
    80-point layouts at 10 % noise). ``smoothing="rgcv"`` uses robust GCV
    (Lukas 2006), ``(gamma + (1 - gamma) tr(A^2)/n) GCV(p)`` with
    ``gamma = 0.1``, which penalises the interpolating end and removed those
    failures in the same experiment.
``"beam"``
    Least squares on products ``X_m(x) Y_n(y)`` of free-free Euler-Bernoulli
    beam functions on the bounding box of ``domain`` (``X_0 = 1``, ``X_1``
    linear, ``X_m = cosh + cos - sigma_m (sinh + sin)`` with
    ``cos(beta) cosh(beta) = 1``, ``beta = 4.7300, 7.8532, 10.9956, ...``), the
    products ordered by wavenumber ``(b_m / l_x)^2 + (b_n / l_y)^2`` and the
    number of products chosen by leave-one-out cross-validation.
``"best"``
    Fits both and keeps, per mode, the one with the smaller leave-one-out
    error; the report says which won.

Rigid-body shapes (the first ``n_rigid`` columns) are always fitted by exact
affine least squares and stay exactly affine (``1``, ``x - x_c``, ``y - y_c``
for the benchmark).

Coordinates are centred on the sensors' bounding-box centre and divided by the
half-diagonal of that box before fitting (the reported TPS ``lambda`` refers
to these normalised coordinates and the kernel ``r^2 log r`` without the
``1/(8 pi)`` factor).

References
----------
G. Wahba and J. Wendelberger, "Some new mathematical methods for variational
objective analysis using splines and cross validation", Monthly Weather Review
108 (1980) 1122-1143.
M. A. Lukas, "Robust generalized cross-validation for choosing the
regularization parameter", Inverse Problems 22 (2006) 1883-1902.
S. Rippa, "An algorithm for selecting a good value for the parameter c in
radial basis function interpolation", Adv. Comput. Math. 11 (1999) 193-210
(leave-one-out residuals ``c_i / (M^-1)_ii``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import scipy.linalg
import scipy.spatial
from scipy.optimize import brentq, minimize_scalar

from ._validate import as_array, as_points, check_positive, fail, readonly
from .spatial import Domain, Rectangle, check_domain

__all__ = ["ModeShapes", "ShapeFit", "complete_shapes", "beam_function", "beam_roots"]

_METHODS = ("tps", "beam", "best")
_GCV_GRID = 121          # log-spaced grid points of the GCV search
_GCV_SPAN = (1e-12, 1e3)  # p = n lambda relative to the largest kernel eigenvalue
_RGCV_GAMMA = 0.1        # robustness parameter of robust GCV (Lukas 2006)
_MAX_BEAM_1D = 12        # beam functions per direction considered
_CV_RESERVE = 6          # CV search keeps >= n_s / 6 residual degrees of freedom


# ---------------------------------------------------------------- beam basis
@lru_cache(maxsize=8)
def beam_roots(n: int) -> tuple[float, ...]:
    """First ``n`` positive roots ``beta_m`` of ``cos(beta) cosh(beta) = 1``.

    These are the free-free Euler-Bernoulli wavenumbers on a unit-length beam:
    4.7300, 7.8532, 10.9956, 14.1372, ... (``beta_m -> (m + 1/2) pi``), see
    Blevins (1979), Formulas for Natural Frequency and Mode Shape, Table 8-1.
    They define the beam-product regression of step I2 (paper Sec. 3.2).

    Parameters
    ----------
    n : int
        Number of roots.

    Returns
    -------
    tuple of float
    """
    out = []
    for m in range(1, int(n) + 1):
        c = (m + 0.5) * np.pi
        # cos(b) - 1/cosh(b) is the numerically stable form of cos(b) cosh(b) - 1
        out.append(brentq(lambda b: np.cos(b) - 1.0 / np.cosh(b), c - 0.5, c + 0.5,
                          xtol=1e-14))
    return tuple(out)


def beam_function(m: int, xi: np.ndarray) -> np.ndarray:
    """Free-free Euler-Bernoulli beam function ``X_m`` on ``[0, 1]`` (paper Sec. 3.2).

    Free-free Euler-Bernoulli beam functions (Blevins 1979), the basis of paper Sec. 5.1.

    The basis of the "2-D Euler-Bernoulli" regression of paper Sec. 5.1 is made
    of products ``X_m(x) Y_n(y)``; the functions follow Blevins (1979), Table 8-1.

    ``X_0 = 1``, ``X_1 = sqrt(3) (2 xi - 1)`` (rigid translation and rotation),
    and for ``m >= 2``, with ``beta = beam_roots(m - 1)[-1]``,

    .. math::

        X_m(\\xi) = \\cosh\\beta\\xi + \\cos\\beta\\xi
                  - \\sigma_m(\\sinh\\beta\\xi + \\sin\\beta\\xi), \\qquad
        \\sigma_m = \\frac{\\cosh\\beta - \\cos\\beta}{\\sinh\\beta - \\sin\\beta},

    evaluated in the overflow- and cancellation-free form
    ``cos t - sigma sin t + (1 + sigma)/2 e^{-t} + g e^{t - beta}`` with
    ``t = beta xi``, ``g = (cos beta - sin beta - e^{-beta}) / d``,
    ``d = 1 - e^{-2 beta} - 2 sin(beta) e^{-beta}`` (all exponentials have
    non-positive arguments). Every ``X_m`` has unit
    mean square on ``[0, 1]``.

    Parameters
    ----------
    m : int
        Index (``m >= 0``).
    xi : array_like
        Normalised coordinate in ``[0, 1]``.

    Returns
    -------
    numpy.ndarray
        Same shape as ``xi``.
    """
    xi = np.asarray(xi, dtype=float)
    if m == 0:
        return np.ones_like(xi)
    if m == 1:
        return np.sqrt(3.0) * (2.0 * xi - 1.0)
    b = beam_roots(m - 1)[-1]
    eb = np.exp(-b)
    den = 1.0 - eb * eb - 2.0 * np.sin(b) * eb
    sigma = (1.0 + eb * eb - 2.0 * np.cos(b) * eb) / den
    t = b * xi
    return (np.cos(t) - sigma * np.sin(t) + 0.5 * (1.0 + sigma) * np.exp(-t)
            + (np.cos(b) - np.sin(b) - eb) * np.exp(t - b) / den)


def _beam_terms(lx: float, ly: float) -> np.ndarray:
    """All products (m, n) ordered by wavenumber (rigid terms first)."""
    b = np.array((0.0, 1.5) + beam_roots(_MAX_BEAM_1D - 2))
    mm, nn = np.meshgrid(np.arange(_MAX_BEAM_1D), np.arange(_MAX_BEAM_1D), indexing="ij")
    mm, nn = mm.ravel(), nn.ravel()
    k2 = (b[mm] / lx) ** 2 + (b[nn] / ly) ** 2
    order = np.lexsort((mm, mm + nn, k2))
    return np.column_stack([mm[order], nn[order]])


def _beam_matrix(xi: np.ndarray, eta: np.ndarray, terms: np.ndarray) -> np.ndarray:
    mx = int(terms[:, 0].max()) + 1
    ny = int(terms[:, 1].max()) + 1
    X = np.column_stack([beam_function(m, xi) for m in range(mx)])
    Y = np.column_stack([beam_function(n, eta) for n in range(ny)])
    return X[:, terms[:, 0]] * Y[:, terms[:, 1]]


# ---------------------------------------------------------------- TPS kernel
def _tps_kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    r2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 0.5 * r2 * np.log(r2)  # r^2 log r = r^2 log(r^2) / 2
    return np.where(r2 > 0, k, 0.0)


# ------------------------------------------------------------------ records
@dataclass(frozen=True)
class ShapeFit:
    """Report row of :func:`complete_shapes` for one mode (step I2, paper Sec. 3.2).

    Completion of one column of ``L_hat`` (paper eq. 4, step I2 of Sec. 3.2).

    The GCV score and effective degrees of freedom follow Wahba & Wendelberger
    (1980); the leave-one-out errors use the hat-matrix identity
    ``r_i / (1 - A_ii)`` (Rippa 1999 for interpolants).

    Attributes
    ----------
    mode : int
        0-based mode index (column of ``L_hat``).
    kind : {"rigid", "flexible"}
    method : {"affine", "tps", "beam"}
        The regression used for this mode (for ``method="best"``: the winner).
    lam : float or None
        TPS smoothing ``lambda`` (normalised coordinates), ``None`` otherwise.
    n_basis : int or None
        Number of beam products, ``None`` otherwise.
    edf : float
        Effective degrees of freedom, the trace of the hat (influence) matrix.
    gcv : float or None
        GCV score ``n ||(I - A) f||^2 / tr(I - A)^2`` of the TPS fit (the plain
        score, also when ``smoothing="rgcv"`` chose ``lambda``; ``None`` at
        ``lambda = 0``).
    cv_error : float
        Relative leave-one-out error ``rms(loo residual) / rms(f)`` of the chosen fit.
    cv_tps, cv_beam : float
        The relative leave-one-out errors of both candidates (NaN if not fitted).
    """

    mode: int
    kind: str
    method: str
    lam: float | None
    n_basis: int | None
    edf: float
    gcv: float | None
    cv_error: float
    cv_tps: float = float("nan")
    cv_beam: float = float("nan")


@dataclass(frozen=True)
class _Fit:
    """Internal result of one regression for all requested columns."""

    coef: np.ndarray           # TPS: (n_c, k) kernel coefficients; beam: (n_terms, k)
    affine: np.ndarray         # (3, k) affine coefficients (zeros for beam)
    lam: np.ndarray            # (k,) or NaN
    n_basis: np.ndarray        # (k,) or 0
    edf: np.ndarray            # (k,)
    gcv: np.ndarray            # (k,) or NaN
    cv: np.ndarray             # (k,) relative LOO error


# --------------------------------------------------------------- ModeShapes
@dataclass(frozen=True, eq=False)
class ModeShapes:
    """Completed mode shapes ``L(rho)`` of paper eq. (3), callable on points.

    ``shapes(xy)`` with ``xy`` of shape ``(n_points, 2)`` (metres) returns the
    ``(n_points, n_modes)`` matrix ``L(rho)``; row ``i`` is ``L(rho_i)``. Built by
    :func:`complete_shapes`; every mode is the sum of an affine part, a
    thin-plate-spline part and a beam-product part (only one of the latter two is
    non-zero per mode).

    Parameters
    ----------
    domain : Rectangle, Disc or Polygon
        Region on which the shapes are defined; evaluation outside raises.
    origin : array_like, shape (2,)
        Centre of the coordinate normalisation (m).
    scale : float
        Length of the coordinate normalisation (m).
    affine : array_like, shape (3, n_modes)
        Coefficients of ``[1, xi, eta]`` (normalised coordinates).
    centers : array_like, shape (n_c, 2)
        TPS centres in normalised coordinates.
    tps : array_like, shape (n_c, n_modes)
        TPS kernel coefficients.
    beam_box : array_like, shape (4,)
        ``(x0, y0, x1, y1)`` of the beam functions (m).
    beam_terms : array_like of int, shape (n_t, 2)
        Products ``(m, n)`` of ``X_m(x) Y_n(y)``.
    beam : array_like, shape (n_t, n_modes)
        Beam-product coefficients.
    n_rigid : int
        Number of rigid-body (exactly affine) modes, listed first.
    sensor_xy : array_like, shape (n_s, 2)
        The sensors the shapes were fitted to (m).
    report : tuple of ShapeFit
        One row per mode.
    tol : float
        Distance (m) by which evaluation points may lie outside ``domain``.

    Raises
    ------
    InputError
        If an array has the wrong shape or non-finite entries, or ``n_rigid``
        is out of range.
    """

    domain: Domain
    origin: np.ndarray
    scale: float
    affine: np.ndarray
    centers: np.ndarray
    tps: np.ndarray
    beam_box: np.ndarray
    beam_terms: np.ndarray
    beam: np.ndarray
    n_rigid: int
    sensor_xy: np.ndarray
    report: tuple[ShapeFit, ...] = field(default=())
    tol: float = 1e-6

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        check_domain(self.domain)
        A = as_array("affine", self.affine, shape=(3, None))
        n_m = A.shape[1]
        set_(self, "affine", readonly(A))
        set_(self, "origin", readonly(as_array("origin", self.origin, shape=(2,))))
        set_(self, "scale", check_positive("scale", self.scale))
        set_(self, "centers", readonly(as_points("centers", self.centers)))
        set_(self, "tps", readonly(as_array("tps", self.tps,
                                            shape=(self.centers.shape[0], n_m))))
        set_(self, "beam_box", readonly(as_array("beam_box", self.beam_box, shape=(4,))))
        terms = np.asarray(self.beam_terms, dtype=int).reshape(-1, 2)
        set_(self, "beam_terms", readonly(terms.copy()))
        set_(self, "beam", readonly(as_array("beam", self.beam, shape=(terms.shape[0], n_m))))
        set_(self, "sensor_xy", readonly(as_points("sensor_xy", self.sensor_xy)))
        if not 0 <= int(self.n_rigid) <= n_m:
            raise fail("n_rigid", f"an integer in [0, {n_m}]", self.n_rigid)
        set_(self, "n_rigid", int(self.n_rigid))
        set_(self, "report", tuple(self.report))
        set_(self, "tol", check_positive("tol", self.tol, strict=False))

    @property
    def n_modes(self) -> int:
        """Number of modes ``n_m``."""
        return self.affine.shape[1]

    @property
    def methods(self) -> tuple[str, ...]:
        """The regression used per mode (``"affine"``, ``"tps"`` or ``"beam"``)."""
        return tuple(r.method for r in self.report)

    def __call__(self, xy: Any) -> np.ndarray:
        """Evaluate ``L(rho)`` (eq. 3) at points.

        Parameters
        ----------
        xy : array_like, shape (n_points, 2)
            Points in metres inside ``domain`` (within ``tol``).

        Returns
        -------
        numpy.ndarray, shape (n_points, n_modes)

        Raises
        ------
        InputError
            If ``xy`` is not an ``(n, 2)`` finite array or a point lies outside
            the domain (the completion is an extrapolation there).
        """
        p = self.domain.check_inside("xy", xy, tol=self.tol)
        u = (p - self.origin) / self.scale
        out = np.column_stack([np.ones(p.shape[0]), u]) @ self.affine
        if self.centers.shape[0] and np.any(self.tps):
            out += _tps_kernel(u, self.centers) @ self.tps
        if self.beam_terms.shape[0] and np.any(self.beam):
            x0, y0, x1, y1 = self.beam_box
            B = _beam_matrix((p[:, 0] - x0) / (x1 - x0), (p[:, 1] - y0) / (y1 - y0),
                             self.beam_terms)
            out += B @ self.beam
        return out

    def report_table(self) -> str:
        """The per-mode report as a fixed-width text table."""
        head = (f"{'mode':>4} {'kind':>8} {'method':>6} {'lambda':>10} {'n_basis':>7} "
                f"{'edf':>6} {'gcv':>10} {'cv_err':>8} {'cv_tps':>8} {'cv_beam':>8}")
        rows = [head]
        for r in self.report:
            lam = "-" if r.lam is None else f"{r.lam:.3g}"
            nb = "-" if r.n_basis is None else str(r.n_basis)
            g = "-" if r.gcv is None else f"{r.gcv:.3g}"
            rows.append(f"{r.mode:>4} {r.kind:>8} {r.method:>6} {lam:>10} {nb:>7} "
                        f"{r.edf:>6.2f} {g:>10} {r.cv_error:>8.2e} {r.cv_tps:>8.2e} "
                        f"{r.cv_beam:>8.2e}")
        return "\n".join(rows)

    def plot(self, modes: Sequence[int] | None = None, **kwargs: Any):
        """Plot completed mode surfaces (paper Fig. 9); see :func:`_plot_shapes.plot_mode_shapes`.

        Requires matplotlib (``pip install spatial-hinf[plot]``).
        """
        from ._plot_shapes import plot_mode_shapes

        return plot_mode_shapes(self, modes, **kwargs)


# ------------------------------------------------------------------ fitting
def _rel(loo: np.ndarray, F: np.ndarray) -> np.ndarray:
    rms_f = np.sqrt(np.mean(F ** 2, axis=0))
    rms_e = np.sqrt(np.mean(loo ** 2, axis=0))
    return np.where(rms_f > 0, rms_e / np.where(rms_f > 0, rms_f, 1.0), rms_e)


def _affine_fit(T: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact affine least squares with leave-one-out residuals."""
    Q, R = np.linalg.qr(T)
    coef = scipy.linalg.solve_triangular(R, Q.T @ F)
    h = (Q ** 2).sum(axis=1)
    res = F - T @ coef
    with np.errstate(divide="ignore", invalid="ignore"):
        loo = res / np.maximum(1.0 - h, 1e-300)[:, None]
    return coef, loo, _rel(loo, F)


def _tps_fit(u: np.ndarray, F: np.ndarray, smoothing: Any) -> _Fit:
    """Smoothed thin-plate spline with GCV (Wahba & Wendelberger 1980)."""
    n, k = F.shape
    T = np.column_stack([np.ones(n), u])
    Qf, Rf = np.linalg.qr(T, mode="complete")
    Q1, Q2, R1 = Qf[:, :3], Qf[:, 3:], Rf[:3]
    K = _tps_kernel(u, u)
    M = Q2.T @ K @ Q2
    e, U = np.linalg.eigh(0.5 * (M + M.T))
    if e[0] <= 1e-12 * e[-1]:
        raise fail("sensor_xy", "distinct sensor positions (the TPS kernel must be "
                   "positive definite on them)", f"smallest kernel eigenvalue {e[0]:.3g}")
    W = Q2 @ U
    Z = W.T @ F  # (n-3, k)

    def gcv(p: float, z: np.ndarray) -> float:
        g = p / (e + p)
        tr = g.sum()
        return n * float(((g * z) ** 2).sum()) / tr ** 2

    def crit(p: float, z: np.ndarray) -> float:
        if smoothing == "gcv":
            return gcv(p, z)
        mu = (3.0 + float(((e / (e + p)) ** 2).sum())) / n  # tr(A^2) / n
        return (_RGCV_GAMMA + (1.0 - _RGCV_GAMMA) * mu) * gcv(p, z)

    ps = np.empty(k)
    if smoothing in ("gcv", "rgcv"):
        grid = e[-1] * np.logspace(np.log10(_GCV_SPAN[0]), np.log10(_GCV_SPAN[1]), _GCV_GRID)
        lgrid = np.log(grid)
        for j in range(k):
            vals = np.array([crit(p, Z[:, j]) for p in grid])
            i = int(np.argmin(vals))
            lo, hi = lgrid[max(i - 1, 0)], lgrid[min(i + 1, _GCV_GRID - 1)]
            res = minimize_scalar(lambda t, z=Z[:, j]: crit(np.exp(t), z), bounds=(lo, hi),
                                  method="bounded", options={"xatol": 1e-6, "maxiter": 200})
            ps[j] = np.exp(res.x) if res.fun <= vals[i] else grid[i]
    else:
        ps[:] = n * check_positive("smoothing", smoothing, strict=False)
    coef = np.empty((n, k))
    affine = np.empty((3, k))
    edf, score, cv = np.empty(k), np.full(k, np.nan), np.empty(k)
    for j in range(k):
        p = ps[j]
        d = 1.0 / (e + p)
        c = W @ (d * Z[:, j])
        coef[:, j] = c
        resid = F[:, j] - K @ c - p * c  # = T a
        affine[:, j] = scipy.linalg.solve_triangular(R1, Q1.T @ resid)
        h = (W ** 2) @ d  # diag of Q2 (M + p I)^-1 Q2^T
        cv[j] = _rel((c / h)[:, None], F[:, [j]])[0]
        edf[j] = n - float((p * d).sum())
        score[j] = gcv(p, Z[:, j]) if p > 0 else np.nan
    return _Fit(coef, affine, ps / n, np.zeros(k, dtype=int), edf, score, cv)


def _beam_fit(xi: np.ndarray, eta: np.ndarray, F: np.ndarray, terms: np.ndarray,
              n_basis: int | None) -> _Fit:
    """Least squares on beam products with the basis size by leave-one-out CV."""
    n, k = F.shape
    kmax = min(n - max(2, int(np.ceil(n / _CV_RESERVE))), terms.shape[0])
    if n_basis is None:
        sizes = range(3, kmax + 1)
    else:
        sizes = [n_basis]
    B_all = _beam_matrix(xi, eta, terms[:kmax if n_basis is None else n_basis])
    best_cv = np.full(k, np.inf)
    best = [None] * k
    for K in sizes:
        B = B_all[:, :K]
        Uq, s, Vt = np.linalg.svd(B, full_matrices=False)
        if s[-1] <= 1e-10 * s[0]:
            if n_basis is not None:
                raise fail("n_basis", f"a beam basis the {n} sensors resolve (full column "
                           "rank on sensor_xy)", f"{K} products of rank "
                           f"{int(np.sum(s > 1e-10 * s[0]))}")
            continue
        h = (Uq ** 2).sum(axis=1)
        if np.any(h > 1 - 1e-8):
            if n_basis is None:
                continue
        coef = Vt.T @ ((Uq.T @ F) / s[:, None])
        res = F - B @ coef
        loo = res / np.maximum(1.0 - h, 1e-12)[:, None]
        rel = _rel(loo, F)
        for j in range(k):
            if rel[j] < best_cv[j] * (1.0 - 1e-6):
                best_cv[j] = rel[j]
                best[j] = (K, coef[:, j])
    if any(b is None for b in best):
        raise fail("sensor_xy", "sensors that resolve at least the affine beam terms",
                   f"{n} sensors")
    nt = max(b[0] for b in best)
    coef = np.zeros((nt, k))
    nb = np.zeros(k, dtype=int)
    for j, (K, c) in enumerate(best):
        coef[:K, j] = c
        nb[j] = K
    return _Fit(coef, np.zeros((3, k)), np.full(k, np.nan), nb, nb.astype(float),
                np.full(k, np.nan), best_cv)


def complete_shapes(model: Any, *, method: str = "best", smoothing: str | float = "gcv",
                    n_basis: int | None = None, domain: Any = None) -> ModeShapes:
    """Complete the sampled mode shapes ``L_hat`` on the stage (identification step I2).

    Each column of ``model.L_hat`` (eq. 4, sampled at ``model.sensor_xy``) becomes
    a function ``L_j(rho)`` so that ``z(rho, t) = L(rho) eta(t)`` (eq. 3).

    Parameters
    ----------
    model : ModalModel
        Model with ``L_hat`` (n_s, n_m), ``sensor_xy`` (n_s, 2) and ``n_rigid``.
        The first ``n_rigid`` columns are fitted by exact affine least squares.
    method : {"best", "tps", "beam"}
        Regression for the flexible modes (see the module docstring);
        ``"best"`` fits both and keeps, per mode, the smaller leave-one-out error.
    smoothing : "gcv", "rgcv" or float
        TPS smoothing ``lambda`` (normalised coordinates): ``"gcv"`` chooses it per
        mode by generalised cross-validation (Wahba & Wendelberger 1980),
        ``"rgcv"`` by robust GCV (Lukas 2006, safer against interpolating noisy
        data), a float fixes it, ``0`` interpolates.
    n_basis : int, optional
        Number of beam products (ordered by wavenumber); default: chosen per mode
        by leave-one-out cross-validation over ``3 .. n_s - 1``.
    domain : Rectangle, Disc or Polygon, optional
        Region of the stage surface the shapes live on (the plate, e.g.
        ``Rectangle(0, 0, 0.46, 0.36)``); all sensors must lie inside. The beam
        functions are built on its bounding box, so it should be the plate with
        its free edges. Default: the sensors' bounding box.

    Returns
    -------
    ModeShapes
        Callable ``xy -> L(rho)`` with the per-mode ``report``.

    Raises
    ------
    InputError
        If the model has no ``sensor_xy``, ``L_hat`` is not finite, a sensor lies
        outside ``domain``, sensors coincide or are collinear, ``method`` or
        ``smoothing`` is invalid, or ``n_basis`` needs more sensors than there are
        (``n_basis > n_s - 1``) or is not resolved by them.

    Notes
    -----
    Leave-one-out residuals are exact for both regressions at their chosen
    hyper-parameter (``(f_i - f_hat_i) / (1 - A_ii)``, which for the TPS equals
    ``c_i / (Q2 (Q2^T K Q2 + n lambda I)^-1 Q2^T)_ii`` and stays valid at
    ``lambda = 0``). They are not nested: the beam size minimises the very LOO
    error that ``"best"`` compares, which favours the beam slightly.

    The beam search keeps at least ``n_s / 6`` residual degrees of freedom: a
    basis of nearly ``n_s`` products interpolates the data, and on a symmetric
    sensor layout it can reproduce a mode exactly at the sensors while
    oscillating in between, which no cross-validation on those sensors can
    detect. ``n_basis`` overrides the search (up to ``n_s - 1``).

    Examples
    --------
    >>> from spatial_hinf.wafer_stage import WaferStage
    >>> from spatial_hinf.spatial import Rectangle
    >>> ws = WaferStage()
    >>> shapes = complete_shapes(ws.model(6), domain=Rectangle(0, 0, ws.lx, ws.ly))
    >>> shapes(ws.wafer.quadrature("gauss", 8)[0]).shape
    (64, 9)
    >>> shapes.methods[:4]
    ('affine', 'affine', 'affine', 'beam')
    """
    if method not in _METHODS:
        raise fail("method", "one of " + ", ".join(repr(m) for m in _METHODS), repr(method))
    if not (isinstance(smoothing, str) and smoothing in ("gcv", "rgcv")):
        if isinstance(smoothing, str):
            raise fail("smoothing", "'gcv', 'rgcv' or a non-negative float", repr(smoothing))
        check_positive("smoothing", smoothing, strict=False)
    xy_raw = getattr(model, "sensor_xy", None)
    if xy_raw is None:
        raise fail("model.sensor_xy", "sensor coordinates (n_s, 2) to complete the shapes on",
                   "None")
    L = as_array("model.L_hat", getattr(model, "L_hat", None), ndim=2)
    xy = as_points("model.sensor_xy", xy_raw, L.shape[0])
    n_s, n_m = L.shape
    n_rigid = int(getattr(model, "n_rigid", 0))
    if not 0 <= n_rigid <= n_m:
        raise fail("model.n_rigid", f"an integer in [0, {n_m}]", n_rigid)
    if domain is None:
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        if np.any(hi - lo <= 0):
            raise fail("model.sensor_xy", "sensors spanning a 2-D region", "collinear sensors")
        domain = Rectangle(lo[0], lo[1], hi[0], hi[1])
    domain = check_domain(domain)
    domain.check_inside("model.sensor_xy", xy)
    if n_basis is not None:
        if isinstance(n_basis, (bool, np.bool_)) or not isinstance(n_basis, (int, np.integer)):
            raise fail("n_basis", "an integer number of beam products", repr(n_basis))
        n_basis = int(n_basis)
        if n_basis < 3:
            raise fail("n_basis", "at least 3 beam products (the affine terms)", n_basis)
        if n_basis > n_s - 1:
            raise fail("n_basis", f"at most n_s - 1 = {n_s - 1} products for the {n_s} sensors "
                       "(fewer sensors than the basis needs)", n_basis)
    if n_s < 4:
        raise fail("model.sensor_xy", "at least 4 sensors", n_s)

    lo, hi = xy.min(axis=0), xy.max(axis=0)
    origin = 0.5 * (lo + hi)
    scale = 0.5 * float(np.hypot(*(hi - lo)))
    u = (xy - origin) / scale
    T = np.column_stack([np.ones(n_s), u])
    if np.linalg.matrix_rank(T, tol=1e-10 * np.sqrt(n_s)) < 3:
        raise fail("model.sensor_xy", "at least 3 non-collinear sensors", "collinear sensors")
    if np.min(scipy.spatial.distance.pdist(u)) <= 1e-12:
        raise fail("model.sensor_xy", "distinct sensor positions", "coincident sensors")

    affine = np.zeros((3, n_m))
    tps = np.zeros((n_s, n_m))
    x0, y0, x1, y1 = domain.bounds()
    terms = _beam_terms(x1 - x0, y1 - y0)
    n_t = 0
    beam_coef = np.zeros((terms.shape[0], n_m))
    report: list[ShapeFit] = []

    if n_rigid:
        coef, _, cv = _affine_fit(T, L[:, :n_rigid])
        affine[:, :n_rigid] = coef
        for j in range(n_rigid):
            report.append(ShapeFit(j, "rigid", "affine", None, None, 3.0, None, float(cv[j])))
    flex = slice(n_rigid, n_m)
    F = L[:, flex]
    if F.shape[1]:
        ft = fb = None
        if method in ("tps", "best"):
            ft = _tps_fit(u, F, smoothing)
        if method in ("beam", "best"):
            fb = _beam_fit((xy[:, 0] - x0) / (x1 - x0), (xy[:, 1] - y0) / (y1 - y0), F,
                           terms, n_basis)
        for jj in range(F.shape[1]):
            j = n_rigid + jj
            cv_t = float(ft.cv[jj]) if ft is not None else float("nan")
            cv_b = float(fb.cv[jj]) if fb is not None else float("nan")
            use_tps = fb is None or (ft is not None and cv_t <= cv_b)
            if use_tps:
                tps[:, j] = ft.coef[:, jj]
                affine[:, j] = ft.affine[:, jj]
                report.append(ShapeFit(j, "flexible", "tps", float(ft.lam[jj]), None,
                                       float(ft.edf[jj]),
                                       None if np.isnan(ft.gcv[jj]) else float(ft.gcv[jj]),
                                       cv_t, cv_t, cv_b))
            else:
                K = int(fb.n_basis[jj])
                beam_coef[:K, j] = fb.coef[:K, jj]
                n_t = max(n_t, K)
                report.append(ShapeFit(j, "flexible", "beam", None, K, float(fb.edf[jj]),
                                       None, cv_b, cv_t, cv_b))
    return ModeShapes(domain=domain, origin=origin, scale=scale, affine=affine, centers=u,
                      tps=tps, beam_box=np.array([x0, y0, x1, y1]), beam_terms=terms[:n_t],
                      beam=beam_coef[:n_t], n_rigid=n_rigid, sensor_xy=xy,
                      report=tuple(report))
