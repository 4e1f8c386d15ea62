"""Independent H-infinity norm (Bruinsma & Steinbuch 1990 level-set iteration).

The norm is computed with its own algorithm, never with the synthesis code, so
that it can certify controllers (docs "How hinfsyn works": "never trust a solver's word").

References
----------
N. A. Bruinsma and M. Steinbuch, "A fast algorithm to compute the H-infinity norm
of a transfer function matrix", Systems & Control Letters 14 (1990) 287-293.
S. Boyd, V. Balakrishnan and P. Kabamba, "A bisection method for computing the
H-infinity norm of a transfer matrix", Math. Control Signals Systems 2 (1989).
"""

from __future__ import annotations

from typing import Any

import control
import numpy as np
import scipy.linalg as sla
from scipy.optimize import minimize_scalar

from .._validate import as_array, check_positive, fail
from ..lti import bilinear_d2c, eigvals, is_discrete, spectral_bound, ss_data, trailing_triangular

__all__ = ["hinf_norm", "sigma_max"]

_MAX_ITER = 60


def sigma_max(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, omega: float) -> float:
    """Largest singular value of ``D + C (j omega I - A)^{-1} B`` (continuous time)."""
    n = a.shape[0]
    if n == 0:
        g = d.astype(complex)
    else:
        try:
            g = d + c @ np.linalg.solve(1j * omega * np.eye(n) - a, b)
        except np.linalg.LinAlgError:
            return np.inf
    if g.size == 0:
        return 0.0
    return float(np.linalg.norm(g, 2))


def _imag_axis_freqs(a, b, c, d, gamma: float) -> np.ndarray:
    """Frequencies where ``gamma`` is a singular value of G(j omega) (eq. (3) of BS90)."""
    n = a.shape[0]
    p, m = d.shape
    r = d.T @ d - gamma**2 * np.eye(m)
    s = d @ d.T - gamma**2 * np.eye(p)
    ri = np.linalg.inv(r)
    si = np.linalg.inv(s)
    h = np.block(
        [
            [a - b @ ri @ d.T @ c, -gamma * b @ ri @ b.T],
            [gamma * c.T @ si @ c, -a.T + c.T @ d @ ri @ b.T],
        ]
    )
    ev = sla.eigvals(h)
    scale = max(1.0, float(np.max(np.abs(ev)))) if ev.size else 1.0
    tol = 1e-6 * np.abs(ev) + 1e-11 * scale
    hit = np.abs(ev.real) <= tol
    w = np.abs(ev[hit].imag)
    del n
    return np.unique(np.round(w, 14))


def _grid_peaks(a, b, c, d, poles: np.ndarray, top: int = 6) -> tuple[np.ndarray, float]:
    """Frequencies of the largest values of ``sigma_max`` on a log grid, and the grid
    ratio (a lower-bound search only: the values come from the eigen-decomposition of
    ``A``, vectorised, and the caller re-evaluates the returned frequencies exactly)."""
    mags = np.abs(poles)
    mags = mags[mags > 0]
    if not mags.size or not b.size or not c.size:
        return np.zeros(0), 1.0
    # three decades below the slowest pole: a slow pole nearly cancelled by a zero (a
    # controller's copy of an integral-action weight) can leave a peak far below it,
    # where the Hamiltonian's eigenvalues are too small, against its largest, to be told
    # from the imaginary axis
    lo, hi = float(mags.min()) / 1e3, float(mags.max()) * 10.0
    npts = int(min(1000, max(60, 40 * np.log10(hi / lo))))
    w = np.logspace(np.log10(lo), np.log10(hi), npts)
    ratio = float(w[1] / w[0])
    if _defective_tail(a):
        # a shift register (or its bilinear image): defective, no eigenvector basis
        step = max(1, npts // 60)
        return w[::step], ratio**step
    lam, v = np.linalg.eig(a)
    if not np.linalg.cond(v) < 1e10:
        # defective A: a coarse grid, evaluated exactly
        step = max(1, npts // 60)
        return w[::step], ratio**step
    cv = c @ v
    vb = np.linalg.solve(v, b)
    g = d[None, :, :] + np.einsum("pn,wn,nm->wpm", cv, 1.0 / (1j * w[:, None] - lam[None, :]),
                                  vb)
    val = np.linalg.norm(g, ord=2, axis=(1, 2))
    val[~np.isfinite(val)] = 0.0
    return w[np.argsort(val)[::-1][:top]], ratio


def _defective_tail(a: np.ndarray) -> bool:
    """``A`` ends in a triangular block (:func:`~spatial_hinf.lti.trailing_triangular`) of
    one repeated eigenvalue with couplings below its diagonal: a nontrivial Jordan
    structure, so ``A`` has no eigenvector basis (known without the ``O(n^3)`` test)."""
    split = trailing_triangular(a)
    if split is None or split[1] == 0:
        return False
    diag = np.diagonal(a[split[0]:, split[0]:])
    return bool(np.all(diag == diag[0]))


def _ripple_peak(many: Any, register: int) -> tuple[float, float]:
    """Largest value of ``many`` on a grid uniform in the discrete frequency, zoomed in on.

    A loop ending in a shift register of ``register`` states ripples with period
    ``2 pi / register`` in the discrete frequency ``theta``, finer than the log grid:
    ``4 register`` points resolve it, and the three best are zoomed in on (9 points,
    a quarter of the interval at a time, to 1e-10 rad/sample), all evaluated exactly by
    ``many`` (:func:`_discrete_sigma`, vectorised). A lower bound only: the level
    iteration then starts at the peak and typically needs a single Hamiltonian
    eigenvalue problem to confirm it. Returns ``(value, w)`` with ``w = tan(theta / 2)``
    the continuous frequency of the bilinear map.
    """
    K = 4 * register
    half = np.pi / K
    th = np.linspace(0.0, np.pi, K + 1)
    val = many(np.tan(th / 2.0))
    centres = th[np.argsort(val)[::-1][:3]]
    best, tbest = float(val.max()), float(th[int(val.argmax())])
    sub = np.linspace(-1.0, 1.0, 9)
    while half > 1e-10:
        pts = np.clip(centres[:, None] + half * sub[None, :], 0.0, np.pi)
        v = many(np.tan(pts.ravel() / 2.0)).reshape(pts.shape)
        k = v.argmax(axis=1)
        if v.max() > best:
            best, tbest = float(v.max()), float(pts.ravel()[int(v.argmax())])
        centres, half = pts[np.arange(len(centres)), k], half / 4.0
    return best, float(np.tan(tbest / 2.0))


def _hinf_continuous(a, b, c, d, rtol: float, sig: Any = None,
                     ripple: tuple[Any, int] | None = None) -> tuple[float, float]:
    """Return ``(norm, peak frequency)`` of a stable continuous system.

    ``sig(omega)`` evaluates the largest singular value; by default on ``(a, b, c, d)``.
    For a discrete system mapped by the bilinear transform, the caller passes the
    evaluation of the *original* discrete realisation at ``z = (1 + j w)/(1 - j w)``:
    the mapped realisation only locates the crossing frequencies, and near z = 1 it
    can be too ill-conditioned to give values (``A + I`` nearly singular). ``ripple``:
    ``(many, n_2)`` when the discrete realisation ends in a shift register of ``n_2``
    states, whose ripple :func:`_ripple_peak` resolves for the initial bound.
    """
    if sig is None:
        def sig(w: float) -> float:
            return sigma_max(a, b, c, d, w)
    n = a.shape[0]
    dnorm = float(np.linalg.norm(d, 2)) if d.size else 0.0
    if n == 0 or b.size == 0 or c.size == 0:
        return dnorm, np.inf
    best, wbest = _initial_peak(a, b, c, d, sig, dnorm, ripple)
    if best == 0.0:
        return 0.0, 0.0
    return _level_iteration(a, b, c, d, sig, rtol, best, wbest)


def _initial_peak(a, b, c, d, sig: Any, dnorm: float,
                  ripple: tuple[Any, int] | None) -> tuple[float, float]:
    """Initial lower bound ``(value, frequency)`` of the peak: DC, infinity (``dnorm``) and
    the pole frequencies (BS90 Sec. 3), the shift register's ripple, a grid's peaks."""
    poles = eigvals(a)
    cand = [0.0]
    cand += list(np.abs(poles.imag[poles.imag > 0]))
    cand += list(np.abs(poles))
    best, wbest = dnorm, np.inf
    for w in cand:
        v = sig(w)
        if v > best:
            best, wbest = v, w
    # safeguard: a logarithmic grid over the poles' frequency range, its largest values
    # re-evaluated exactly. The Hamiltonian of a stiff closed loop (a high-gain controller
    # pole far outside the plant's band) can push the crossing eigenvalues off the axis,
    # and the level iteration would then stop at the initial bound
    if ripple:
        v, w = _ripple_peak(*ripple)
        if v > best:
            best, wbest = v, w
    gw, ratio = _grid_peaks(a, b, c, d, poles)
    for w in gw:
        v = sig(w)
        if v > best:
            best, wbest = v, w
            # the peak lies within one grid step of its best grid point
            res = minimize_scalar(lambda x: -sig(x), bounds=(w / ratio, w * ratio),
                                  method="bounded", options={"xatol": 1e-10 * w})
            if -res.fun > best:
                best, wbest = float(-res.fun), float(res.x)
    return best, wbest


def _level_iteration(a, b, c, d, sig: Any, rtol: float, best: float,
                     wbest: float) -> tuple[float, float]:
    """The level-set iteration of BS90 from the lower bound ``best`` (at ``wbest``), then a
    local polish of the peak; ``(norm, peak frequency)``."""
    for _ in range(_MAX_ITER):
        gamma = (1.0 + 2.0 * rtol) * best
        w = _imag_axis_freqs(a, b, c, d, gamma)
        if w.size == 0:
            break
        ws = np.sort(w)
        if ws.size == 1:
            mids = ws
        else:
            mids = 0.5 * (ws[:-1] + ws[1:])
        improved = False
        for wm in mids:
            v = sig(wm)
            if v > best:
                best, wbest, improved = v, wm, True
        if not improved:
            break
    # Local polish of the peak (guards against a pair of imaginary eigenvalues that rounding
    # pushed off the axis when gamma is just below the peak).
    if np.isfinite(wbest):
        lo, hi = (0.0, 1e-6) if wbest == 0 else (wbest * (1 - 1e-3), wbest * (1 + 1e-3))
        res = minimize_scalar(lambda x: -sig(x), bounds=(lo, hi),
                              method="bounded", options={"xatol": 1e-12 * max(1.0, hi)})
        if -res.fun > best:
            best, wbest = float(-res.fun), float(res.x)
    return best * (1.0 + 2.0 * rtol), wbest


def hinf_norm(sys: Any, *, rtol: float = 1e-9) -> float:
    """H-infinity norm of a continuous or discrete ``control.StateSpace``.

    Continuous systems use the Hamiltonian level-set iteration of Bruinsma &
    Steinbuch (1990) (Boyd-Balakrishnan-Kabamba 1989): at a level ``gamma`` the
    imaginary eigenvalues of the Hamiltonian (BS90 eq. (3)) are the frequencies where
    ``gamma`` is a singular value of ``G(j omega)``; the level is raised to the largest
    singular value at the interval midpoints until no crossing remains, then the peak is
    polished locally. Discrete systems are mapped exactly to continuous time with the
    bilinear map ``s = (z - 1)/(z + 1)`` (unit circle onto the imaginary axis, so the
    norm is unchanged) instead of a symplectic pencil. The iteration count is bounded.

    Parameters
    ----------
    sys : control.StateSpace or array_like
        The system (a matrix is a static gain).
    rtol : float
        Relative accuracy; the returned value is an upper bound ``(1 + 2 rtol)`` above
        the best frequency-response value found.

    Returns
    -------
    float
        The norm; ``inf`` for unstable (or marginally stable) systems.

    Raises
    ------
    InputError
        If ``sys`` is not a state-space system or matrix, or has non-finite entries.
    """
    rtol = check_positive("rtol", rtol)
    if not isinstance(sys, control.StateSpace):
        if isinstance(sys, control.LTI):
            raise fail("sys", "a control.StateSpace or a matrix", type(sys).__name__)
        dmat = np.atleast_2d(as_array("sys", sys, ndim=(0, 1, 2)))
        return float(np.linalg.norm(dmat, 2)) if dmat.size else 0.0
    a, b, c, d = ss_data(sys)
    for nm, mat in (("sys.A", a), ("sys.B", b), ("sys.C", c), ("sys.D", d)):
        as_array(nm, mat)
    disc = is_discrete(sys)
    if a.shape[0] and spectral_bound(a, disc) >= (1.0 if disc else 0.0):
        return np.inf
    a, b, c = _balance(a, b, c)
    sig, ripple = _discrete_sigma(a, b, c, d) if disc else (None, None)
    if disc:
        a, b, c, d = bilinear_d2c(a, b, c, d)
    if a.shape[0] and spectral_bound(a, False) >= 0.0:
        return np.inf
    return float(_hinf_continuous(a, b, c, d, rtol, sig, ripple)[0])


def _discrete_sigma(a: np.ndarray, b: np.ndarray, c: np.ndarray,
                    d: np.ndarray) -> tuple[Any, tuple[Any, int] | None]:
    """sigma_max of the discrete system at the image ``z = (1 + j w)/(1 - j w)`` of ``s = j w``.

    A realisation ending in a banded triangular block
    (:func:`~spatial_hinf.lti.trailing_triangular`: a shift register, e.g. the preview
    states of a feedforward loop) is evaluated exactly by block back substitution,
    ``O(n_1^3 + n_2 q)`` instead of ``O((n_1 + n_2)^3)``. Returns ``(sig, ripple)``:
    ``ripple = (many, n_2)`` for such a block, ``many(w)`` the same values at an array
    of frequencies at once (:func:`_resolvent_banded_many`); ``None`` without one.
    """
    n = a.shape[0]
    band = trailing_triangular(a)
    band = band if band is not None and band[1] <= _MAX_BAND else None
    if band:
        band = _band_storage(a, *band)

    def sig(w: float) -> float:
        z = (1.0 + 1j * w) / (1.0 - 1j * w) if np.isfinite(w) else -1.0 + 0j
        if n == 0:
            g = d.astype(complex)
        else:
            try:
                g = d + c @ (_resolvent_banded(a, b, z, band) if band else
                             np.linalg.solve(z * np.eye(n) - a, b))
            except (np.linalg.LinAlgError, ValueError):
                return np.inf
        return float(np.linalg.norm(g, 2)) if g.size else 0.0

    if not band:
        return sig, None

    def many(w: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(np.isfinite(w), (1.0 + 1j * w) / (1.0 - 1j * w), -1.0 + 0j)
        g = d[None] + c @ _resolvent_banded_many(a, b, z, band)
        val = (np.sqrt(np.sum(np.abs(g[:, :, 0]) ** 2, axis=1)) if g.shape[2] == 1 else
               np.linalg.norm(g, 2, axis=(1, 2)))
        return np.where(np.isfinite(val), val, 0.0)

    return sig, (many, n - band[0])


def _band_storage(a: np.ndarray, k: int, q: int) -> tuple[int, int, np.ndarray, np.ndarray]:
    """``(k, q, -A22 in LAPACK lower band storage, diag A22)`` for :func:`_resolvent_banded`
    (``ab[i - j, j] = -A22[i, j]``), formed once per system."""
    n2 = a.shape[0] - k
    ab = np.zeros((q + 1, n2), dtype=complex)
    for o in range(1, q + 1):
        ab[o, :n2 - o] = -np.diagonal(a[k:, k:], -o)
    return k, q, ab, np.diagonal(a[k:, k:]).copy()


#: Widest band of a trailing triangular block evaluated by banded back substitution.
_MAX_BAND = 16


def _resolvent_banded(a: np.ndarray, b: np.ndarray, z: complex,
                      band: tuple[int, int, np.ndarray, np.ndarray]) -> np.ndarray:
    """``(zI - A)^{-1} B`` for the block-triangular ``A`` of
    :func:`~spatial_hinf.lti.trailing_triangular` (``band`` from :func:`_band_storage`):
    ``x2 = (zI - A22)^{-1} B2`` (banded, lower), then ``x1 = (zI - A11)^{-1}(B1 + A12 x2)``."""
    k, q, ab, diag = band
    ab = ab.copy()
    ab[0] = z - diag
    x2 = sla.solve_banded((q, 0), ab, b[k:].astype(complex), check_finite=False)
    x1 = np.linalg.solve(z * np.eye(k) - a[:k, :k], b[:k] + a[:k, k:] @ x2)
    return np.vstack([x1, x2])


def _resolvent_banded_many(a: np.ndarray, b: np.ndarray, z: np.ndarray,
                           band: tuple[int, int, np.ndarray, np.ndarray]) -> np.ndarray:
    """:func:`_resolvent_banded` at an array of ``z`` at once, shape ``(len(z), n, m)``:
    the banded block by forward substitution row by row, vectorised over ``z``."""
    k, q, ab, diag = band
    n2 = a.shape[0] - k
    b2 = b[k:].astype(complex)
    x2 = np.empty((z.size, n2, b.shape[1]), dtype=complex)
    den = z[:, None] - diag[None, :]
    for i in range(n2):
        acc = np.broadcast_to(b2[i], (z.size, b.shape[1])).copy()
        for o in range(1, min(q, i) + 1):  # ab[o, i - o] = -A22[i, i - o]
            acc -= ab[o, i - o] * x2[:, i - o]
        x2[:, i] = acc / den[:, i, None]
    rhs = b[None, :k] + a[:k, k:] @ x2
    x1 = np.linalg.solve(z[:, None, None] * np.eye(k) - a[:k, :k], rhs)
    return np.concatenate([x1, x2], axis=1)


def _balance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, ...]:
    """Exact diagonal similarity (powers of 2) equilibrating ``A`` (LAPACK gebal).

    A badly scaled realisation -- e.g. a closed loop holding a controller's copy
    of the plant, with states spanning 1e-6..1e3 -- can make ``A + I`` numerically
    singular although no eigenvalue is near -1; the bilinear map then returns
    garbage. Balancing first removes that; the transfer function is unchanged.
    """
    if a.shape[0] == 0:
        return a, b, c
    _, (sc, _) = sla.matrix_balance(a, permute=False, separate=True)
    return a * sc[None, :] / sc[:, None], b / sc[:, None], c * sc[None, :]

