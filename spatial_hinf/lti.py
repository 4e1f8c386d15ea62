"""LTI plumbing below both the synthesis engine and the design code.

State-space data, the generalized-plant partition, the lower LFT, the exact bilinear
maps between discrete and continuous time, the package's one state balancer and a
discrete simulator. Nothing here knows about H-infinity synthesis, plants of the
paper or simulations: :mod:`spatial_hinf.synthesis`, :mod:`spatial_hinf.plant`,
:mod:`spatial_hinf.feedforward` and :mod:`spatial_hinf.simulation` all import from here
(``lft`` is *the* lower linear fractional transformation of the package, re-exported
as ``spatial_hinf.synthesis.lft``).

Conventions (docs "Conventions", as python-control / SLICOT): the plant has inputs
``[w; u]`` and outputs ``[z; y]``; the last ``ncon`` inputs are controls, the
last ``nmeas`` outputs are measurements and the controller closes ``u = K y``::

        z <--+-------+<-- w
             |   P   |
        y +--+-------+<-+ u
          |             |
          +---->[ K ]---+          closed loop = F_l(P, K)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from ._validate import as_array, fail
from .errors import InputError

__all__ = [
    "Partition",
    "lft",
    "partition",
    "validate_plant",
    "ss_data",
    "make_ss",
    "is_discrete",
    "bilinear_d2c",
    "bilinear_c2d",
    "bilinear_scale",
    "balance_scaling",
    "d22_loop_shift",
    "strictly_stable",
    "balance_states",
    "controller_to",
    "dc_gain",
    "dlsim",
    "inverse",
    "dt_compatible",
    "eig_bound",
    "p11_peak",
    "plant_copy_loop",
    "copy_error_loop",
    "similarity",
    "spectral_bound",
]


def is_discrete(sys: control.StateSpace) -> bool:
    """True for a discrete-time system (``dt`` a positive number or ``True``)."""
    dt = sys.dt
    return dt is not None and dt is not False and dt != 0


def ss_data(sys: control.StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return float copies ``(A, B, C, D)`` of a state-space system."""
    a = np.array(sys.A, dtype=float).reshape(sys.nstates, sys.nstates)
    b = np.array(sys.B, dtype=float).reshape(sys.nstates, sys.ninputs)
    c = np.array(sys.C, dtype=float).reshape(sys.noutputs, sys.nstates)
    d = np.array(sys.D, dtype=float).reshape(sys.noutputs, sys.ninputs)
    return a, b, c, d


def make_ss(a: Any, b: Any, c: Any, d: Any, dt: Any) -> control.StateSpace:
    """Build a ``control.StateSpace`` without any state removal, also for zero states."""
    d = np.atleast_2d(np.asarray(d, dtype=float))
    p, m = d.shape
    n_a = int(round(np.sqrt(np.size(a))))
    a = np.asarray(a, dtype=float).reshape(n_a, n_a)
    n = a.shape[0]
    b = np.asarray(b, dtype=float).reshape(n, m)
    c = np.asarray(c, dtype=float).reshape(p, n)
    return control.StateSpace(a, b, c, d, dt)


def spectral_bound(a: np.ndarray, discrete: bool) -> float:
    """Spectral radius (discrete) or spectral abscissa (continuous) of ``a``.

    Returns ``0.0`` (discrete) or ``-inf`` (continuous) for an empty matrix.
    """
    return eig_bound(eigvals(a), discrete)


def eigvals(a: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``a``; of ``A11`` and the diagonal of ``A22`` when ``a`` is block upper
    triangular with a lower-triangular trailing block (:func:`trailing_triangular`: a
    shift register, or its bilinear image), exactly and at ``O(k^3)`` instead of ``O(n^3)``."""
    a = np.asarray(a, dtype=float)
    split = trailing_triangular(a)
    if split is None:
        return np.linalg.eigvals(a)
    k = split[0]
    return np.r_[np.linalg.eigvals(a[:k, :k]), np.diagonal(a[k:, k:])]


def trailing_triangular(a: np.ndarray, min_size: int = 32) -> tuple[int, int] | None:
    """``(k, q)`` when ``A = [[A11, A12], [0, A22]]`` with ``A22 = A[k:, k:]`` lower
    triangular of bandwidth ``q`` (exact zeros above its diagonal and in ``A[k:, :k]``);
    ``k`` is the smallest such split, ``None`` if ``A22`` would have fewer than
    ``min_size`` states (where the structure does not pay)."""
    n = a.shape[0]
    if n < min_size:
        return None
    nz = a != 0
    has = nz.any(axis=1)
    idx = np.arange(n)
    first = np.where(has, nz.argmax(axis=1), n)
    last = np.where(has, n - 1 - nz[:, ::-1].argmax(axis=1), -1)
    below = np.flip(np.logical_and.accumulate(np.flip(last <= idx)))  # rows i.. lower
    low = np.flip(np.minimum.accumulate(np.flip(first)))  # first column of rows i..
    ok = np.flatnonzero(below & (low >= idx))
    if not ok.size or n - int(ok[0]) < min_size:
        return None
    k = int(ok[0])
    rows = has[k:]
    q = int((idx[k:][rows] - first[k:][rows]).max()) if rows.any() else 0
    return k, q


def eig_bound(ev: np.ndarray, discrete: bool) -> float:
    """:func:`spectral_bound` from the eigenvalues ``ev``."""
    if ev.size == 0:
        return 0.0 if discrete else -np.inf
    return float(np.max(np.abs(ev)) if discrete else np.max(ev.real))


def strictly_stable(ev: np.ndarray, dt: Any, rtol: float = 1e-9) -> bool:
    """All eigenvalues strictly stable with a relative margin, in continuous-time terms.

    Continuous: ``Re s < -rtol max(1, |s|)``. Discrete: the same test on the exact bilinear
    images ``s = (2/Ts)(z - 1)/(z + 1)``, so that a pole is judged alike in both domains
    (a weight's pole at ``s = -1e-6`` lies 5e-11 inside the unit circle at 10 kHz, closer
    than any margin on ``|z|`` of the continuous test's size).
    """
    ev = np.asarray(ev, dtype=complex)
    if ev.size == 0:
        return True
    if dt not in (0, None, False):
        if np.any(np.abs(ev) >= 1.0) or np.any(np.abs(ev + 1.0) == 0.0):
            return False
        ev = bilinear_scale(dt) * (ev - 1.0) / (ev + 1.0)
    return bool(np.all(ev.real < -rtol * np.maximum(1.0, np.abs(ev))))


@dataclass(frozen=True)
class Partition:
    """The blocks of a generalized plant ``P`` (inputs ``[w; u]``, outputs ``[z; y]``)."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray
    dt: Any

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def dims(self) -> tuple[int, int, int, int]:
        """``(m1, m2, p1, p2)``: sizes of w, u, z, y."""
        return self.B1.shape[1], self.B2.shape[1], self.C1.shape[0], self.C2.shape[0]

    @property
    def discrete(self) -> bool:
        return self.dt is not None and self.dt is not False and self.dt != 0

    def to_ss(self) -> control.StateSpace:
        """Reassemble the plant as one ``control.StateSpace``."""
        b = np.hstack([self.B1, self.B2])
        c = np.vstack([self.C1, self.C2])
        d = np.block([[self.D11, self.D12], [self.D21, self.D22]])
        return make_ss(self.A, b, c, d, self.dt)

    def replace(self, **kw: Any) -> Partition:
        fields = {k: getattr(self, k) for k in self.__dataclass_fields__}
        fields.update(kw)
        return Partition(**fields)


def validate_plant(P: Any, nmeas: Any, ncon: Any, name: str = "P") -> None:
    """Check that ``P`` is a finite ``control.StateSpace`` and ``nmeas``/``ncon`` fit it.

    Raises
    ------
    InputError
        Naming the argument, with expected versus found.
    """
    if not isinstance(P, control.StateSpace):
        raise fail(name, "a control.StateSpace generalized plant", type(P).__name__)
    for mname, mat in (("A", P.A), ("B", P.B), ("C", P.C), ("D", P.D)):
        as_array(f"{name}.{mname}", mat)  # finite, numeric
    for arg, val, total, what in (
        ("nmeas", nmeas, P.noutputs, "outputs"),
        ("ncon", ncon, P.ninputs, "inputs"),
    ):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)):
            raise fail(arg, "an integer", repr(val))
        if not 1 <= int(val) < total:
            raise fail(
                arg,
                f"an integer in [1, {total - 1}] (the plant has {total} {what}; "
                "at least one must remain for the performance channel)",
                int(val),
            )


def partition(P: control.StateSpace, nmeas: int, ncon: int) -> Partition:
    """Split ``P`` into its blocks (last ``ncon`` inputs, last ``nmeas`` outputs)."""
    a, b, c, d = ss_data(P)
    m1 = b.shape[1] - ncon
    p1 = c.shape[0] - nmeas
    return Partition(
        A=a,
        B1=b[:, :m1],
        B2=b[:, m1:],
        C1=c[:p1, :],
        C2=c[p1:, :],
        D11=d[:p1, :m1],
        D12=d[:p1, m1:],
        D21=d[p1:, :m1],
        D22=d[p1:, m1:],
        dt=P.dt,
    )


def dt_compatible(dt_p: Any, dt_k: Any) -> bool:
    if dt_k is None:
        return True
    pd = dt_p is not None and dt_p is not False and dt_p != 0
    kd = dt_k is not False and dt_k != 0
    if pd != kd:
        return False
    if pd and dt_k is not True and dt_p is not True:
        return bool(np.isclose(float(dt_p), float(dt_k), rtol=1e-12, atol=0))
    return True


def lft(P: control.StateSpace, K: Any, nmeas: int, ncon: int) -> control.StateSpace:
    """Lower linear fractional transformation ``F_l(P, K)`` (``u = K y``, positive feedback).

    The closed loop of paper Fig. 7 (Zhou, Doyle & Glover 1996, Sec. 10.1).

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant with inputs ``[w; u]`` and outputs ``[z; y]``.
    K : control.StateSpace or array_like
        Controller from ``y`` (``nmeas``) to ``u`` (``ncon``); a matrix is a static gain.
    nmeas, ncon : int
        Number of measurements (last outputs of P) and controls (last inputs of P).

    Returns
    -------
    control.StateSpace
        Closed loop from ``w`` to ``z`` with states ``[x_P; x_K]`` and the plant's ``dt``.

    Raises
    ------
    InputError
        Bad plant/controller type or dimensions, mismatched sampling time, or an
        ill-posed interconnection (``I - D22 D_K`` singular).
    """
    validate_plant(P, nmeas, ncon)
    if not isinstance(K, control.StateSpace):
        dk = as_array("K", K, ndim=(0, 1, 2))
        dk = np.atleast_2d(dk)
        K = make_ss(np.zeros((0, 0)), np.zeros((0, dk.shape[1])), np.zeros((dk.shape[0], 0)), dk,
                    None)
    if K.ninputs != nmeas or K.noutputs != ncon:
        raise fail("K", f"a controller with {nmeas} inputs and {ncon} outputs",
                   f"{K.ninputs} inputs and {K.noutputs} outputs")
    if not dt_compatible(P.dt, K.dt):
        raise fail("K.dt", f"the plant's sampling time {P.dt!r}", repr(K.dt))
    pt = partition(P, nmeas, ncon)
    ak, bk, ck, dk = ss_data(K)
    for nm, mat in (("K.A", ak), ("K.B", bk), ("K.C", ck), ("K.D", dk)):
        as_array(nm, mat)
    e = np.eye(nmeas) - pt.D22 @ dk
    if np.linalg.cond(e) > 1e12:
        raise InputError("K: expected a well-posed interconnection (I - D22 D_K invertible), "
                         f"found cond(I - D22 D_K) = {np.linalg.cond(e):.3g}")
    z = np.linalg.inv(e)
    # y = Z (C2 x + D22 CK xk + D21 w);  u = CK xk + DK y
    y_x, y_k, y_w = z @ pt.C2, z @ pt.D22 @ ck, z @ pt.D21
    u_x, u_k, u_w = dk @ y_x, ck + dk @ y_k, dk @ y_w
    a = np.block([[pt.A + pt.B2 @ u_x, pt.B2 @ u_k], [bk @ y_x, ak + bk @ y_k]])
    b = np.vstack([pt.B1 + pt.B2 @ u_w, bk @ y_w])
    c = np.hstack([pt.C1 + pt.D12 @ u_x, pt.D12 @ u_k])
    d = pt.D11 + pt.D12 @ u_w
    return make_ss(a, b, c, d, P.dt)


# --------------------------------------------------------------------------------------
# Exact bilinear (Tustin / Moebius) map between discrete and continuous time.
# z = (c + s) / (c - s)  <=>  s = c (z - 1) / (z + 1): unit circle -> imaginary axis,
# open unit disc -> open left half plane, so stability and the H-inf norm are preserved.
# --------------------------------------------------------------------------------------


def controller_to(ak, bk, ck, dk, t: np.ndarray):
    """State transformation ``x^ = diag(t) x^~`` of a controller designed on a plant in the
    coordinates ``x~`` (``x = diag(t) x~``): a plant-copy controller stays a copy of the
    plant in ``x``; the transfer function is unchanged."""
    return ak * t[:, None] / t[None, :], bk * t[:, None], ck / t[None, :], dk


def plant_copy_loop(pt: Partition, af: np.ndarray, bf: np.ndarray, ak, bk, ck, dk,
                    rtol: float = 1e-10) -> tuple[np.ndarray, ...] | None:
    """The exact ``n``-state closed loop of a plant-copy controller, or ``None``.

    ``K`` is a copy of the plant driven by its disturbance estimate when (checked on the
    matrices, relative ``rtol``) ``A_K = A_f + B2 C_K`` and ``B_K = B_f + B2 D_K``, with
    ``A_f = A - B_f C2`` and ``B_f = B1 D21^{-1}`` (disturbance feedforward; ``A_f = A``,
    ``B_f = B1`` when ``y = w``). The error ``x - x^`` then obeys ``e' = A_f e``,
    uncontrollable from ``w``, and ``F_l(P, K)`` (``D22 = 0``) is exactly
    ``(A + B2 C_K + B2 D_K C2, B1 + B2 D_K D21, C1 + D12 C_K + D12 D_K C2, D11 + D12 D_K
    D21)``, realised with the controller's own matrices as ``A_K + B_K C2`` and
    ``B_K D21`` (for ``y = w``: ``A_K`` and ``B_K``); the closed-loop spectrum is that of
    this system and of ``A_f``. The full loop's realisation carries rounding noise of
    about ``eps ||P11||``, which can exceed the norm of a nearly exact tracking loop.
    """
    if np.shape(ak) != pt.A.shape:
        return None
    b2 = pt.B2
    ra = np.linalg.norm(ak - af - b2 @ ck) / max(
        np.linalg.norm(af) + np.linalg.norm(b2 @ ck), 1e-300)
    rb = np.linalg.norm(bk - bf - b2 @ dk) / max(
        np.linalg.norm(bf) + np.linalg.norm(b2 @ dk), 1e-300)
    if not max(ra, rb) < rtol:
        return None
    return (ak + bk @ pt.C2, bk @ pt.D21, pt.C1 + pt.D12 @ ck + pt.D12 @ dk @ pt.C2,
            pt.D11 + pt.D12 @ dk @ pt.D21)


def copy_error_loop(pt: Partition, ak, bk, ck, dk) -> tuple[np.ndarray, ...]:
    """``F_l(pt, K)`` (``D22 = 0``) of a controller with the plant's order in the
    coordinates ``(x^, e = x - x^)``: an exact similarity of the full loop.

    With ``G = B2 D_K - B_K`` the loop is::

        x^' = (A_K + B_K C2) x^ + B_K C2 e + B_K D21 w
        e'  = (A + B2 C_K - A_K + G C2) x^ + (A + G C2) e + (B1 + G D21) w
        z   = (C1 + D12 C_K + D12 D_K C2) x^ + (C1 + D12 D_K C2) e + (D11 + D12 D_K D21) w

    For a plant copy (:func:`plant_copy_loop`) the blocks that excite ``e`` vanish in
    exact arithmetic: with the controller's matrices rounded to double precision they are
    differences of nearly equal terms as large as the controller's gain, and ``A_K + B_K
    C2`` cancels ``B_f C2`` within ``A_K``. So every block is formed in extended precision
    (``numpy.longdouble``) and rounded once: the realisation is the loop of the given
    matrices to double rounding of each block, where the full loop's ``(x, x^)``
    realisation cancels those terms only implicitly (in its response), at a rounding error
    of ``eps`` times the gain.
    """
    ext = np.longdouble
    a, b1, b2, c1, c2, d11, d12, d21 = (np.asarray(getattr(pt, k), dtype=ext) for k in (
        "A", "B1", "B2", "C1", "C2", "D11", "D12", "D21"))
    ake, bke, cke, dke = (np.asarray(m, dtype=ext) for m in (ak, bk, ck, dk))
    g = b2 @ dke - bke
    ce = c1 + d12 @ dke @ c2
    blocks = (np.block([[ake + bke @ c2, bke @ c2], [a + b2 @ cke - ake + g @ c2, a + g @ c2]]),
              np.vstack([bke @ d21, b1 + g @ d21]), np.hstack([ce + d12 @ cke, ce]),
              d11 + d12 @ dke @ d21)
    return tuple(np.asarray(m, dtype=float) for m in blocks)


def similarity(pt: Partition, t: np.ndarray, ti: np.ndarray) -> Partition:
    """State transformation ``x = T x~`` (``ti`` = ``T^{-1}``)."""
    return pt.replace(A=ti @ pt.A @ t, B1=ti @ pt.B1, B2=ti @ pt.B2, C1=pt.C1 @ t, C2=pt.C2 @ t)


def balance_scaling(a: np.ndarray, b: np.ndarray, c: np.ndarray,
                    max_sweeps: int = 100) -> np.ndarray:
    """State scaling ``d`` (powers of 2) balancing ``[[A, B], [C, 0]]`` (SLICOT TB01ID).

    In ``x = diag(d) x~`` the row norm (of ``A`` off its diagonal, and ``B``) and the column
    norm (of ``A`` off its diagonal, and ``C``) of every state are nearly equal, so no
    state carries the magnitude of another's input or output: Riccati pencils, LMIs and
    frequency responses then see matrices of comparable size. The similarity is exact
    in floating point (powers of 2); a state whose row or column is zero keeps ``d = 1``.
    """
    aa, ba, ca = np.abs(a), np.abs(b), np.abs(c)
    n = aa.shape[0]
    np.fill_diagonal(aa, 0.0)
    d = np.ones(n)
    for _ in range(max_sweeps):
        done = True
        for i in range(n):
            col = aa[:, i].sum() + ca[:, i].sum()
            row = aa[i, :].sum() + ba[i, :].sum()
            if col == 0.0 or row == 0.0:
                continue
            f = 2.0 ** np.round(0.5 * np.log2(row / col))
            if f == 1.0 or (col * f + row / f) >= 0.95 * (col + row):
                continue
            done = False
            d[i] *= f
            aa[:, i] *= f
            ca[:, i] *= f
            aa[i, :] /= f
            ba[i, :] /= f
        if done:
            break
    return d


def balance_states(pt: Partition, with_scaling: bool = False) -> Any:
    """``pt`` in the coordinates of :func:`balance_scaling` (with ``B = [B1 B2]``,
    ``C = [C1; C2]``); with ``with_scaling`` also ``d`` of ``x = diag(d) x~``."""
    d = balance_scaling(pt.A, np.hstack([pt.B1, pt.B2]), np.vstack([pt.C1, pt.C2]))
    out = pt.replace(A=pt.A * d[None, :] / d[:, None], B1=pt.B1 / d[:, None],
                     B2=pt.B2 / d[:, None], C1=pt.C1 * d[None, :], C2=pt.C2 * d[None, :])
    return (out, d) if with_scaling else out


def bilinear_d2c(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Map a discrete realisation to continuous time with ``s = scale (z - 1)/(z + 1)``.

    ``G_c(s) = G_d(z)`` exactly, hence ``||G_c||_inf = ||G_d||_inf`` and the same
    stability. Requires ``A + I`` invertible (no pole at ``z = -1``).
    """
    n = a.shape[0]
    if n == 0:
        return a.copy(), b.copy(), c.copy(), d.copy()
    lu = sla.lu_factor(a + np.eye(n))
    aib = sla.lu_solve(lu, b)
    ac = sla.lu_solve(lu, a - np.eye(n))
    cai = sla.lu_solve(lu, c.T, trans=1).T  # C (A+I)^-1
    r2 = np.sqrt(2.0 * scale)
    return scale * ac, r2 * aib, r2 * cai, d - c @ aib


def bilinear_c2d(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`bilinear_d2c` (requires ``scale I - A`` invertible)."""
    n = a.shape[0]
    if n == 0:
        return a.copy(), b.copy(), c.copy(), d.copy()
    an = a / scale
    bn = b / np.sqrt(scale)
    cn = c / np.sqrt(scale)
    lu = sla.lu_factor(np.eye(n) - an)
    ib = sla.lu_solve(lu, bn)
    ad = sla.lu_solve(lu, np.eye(n) + an)
    ci = sla.lu_solve(lu, cn.T, trans=1).T
    r2 = np.sqrt(2.0)
    return ad, r2 * ib, r2 * ci, d + cn @ ib


def bilinear_scale(dt: Any) -> float:
    """Default scale ``2/Ts`` of the bilinear map (1 when ``dt`` is ``True``)."""
    if dt is True:
        return 2.0
    return 2.0 / float(dt)


def dlsim(sys: control.StateSpace, u: np.ndarray) -> np.ndarray:
    """Simulate a discrete state-space system from rest; ``u`` is ``(n_samples, n_in)``."""
    a, b, c, d = ss_data(sys)
    x = np.zeros(a.shape[0])
    y = np.empty((u.shape[0], c.shape[0]))
    bu = u @ b.T
    du = u @ d.T
    for k in range(u.shape[0]):
        y[k] = c @ x + du[k]
        x = a @ x + bu[k]
    return y


def dc_gain(sys: control.StateSpace) -> np.ndarray:
    """Static gain ``D + C (I - A)^{-1} B`` of a discrete system."""
    a, b, c, d = ss_data(sys)
    if a.size == 0:
        return d
    return c @ np.linalg.solve(np.eye(a.shape[0]) - a, b) + d


def p11_peak(S: control.StateSpace, nw: int, nz: int, npts: int = 400) -> float:
    """Peak gain of the ``w -> z`` block of a discrete plant (the open-loop, ``u = 0``,
    norm) on ``npts`` frequencies ``pi t^2``, ``t`` uniform in [0, 1], by one batched solve."""
    a, b, c, d = ss_data(S)
    if a.shape[0] == 0:
        return float(np.linalg.norm(d[:nz, :nw], 2))
    z = np.exp(1j * np.pi * np.linspace(0.0, 1.0, npts) ** 2)
    n = a.shape[0]
    res = np.linalg.solve(z[:, None, None] * np.eye(n) - a,
                          np.broadcast_to(b[:, :nw].astype(complex), (npts, n, nw)))
    g = c[:nz] @ res + d[:nz, :nw]
    return float(np.linalg.norm(g, 2, axis=(1, 2)).max())


def d22_loop_shift(k: tuple, d22: np.ndarray) -> tuple:
    """``K (I + D22 K)^{-1}`` in state space: the controller for ``D22`` of one designed for
    ``D22 = 0`` (and, with ``-D22``, back). ``F_l`` of the two pairs is the same system
    (Zhou, Doyle & Glover 1996, Sec. 17.2)."""
    ak, bk, ck, dk = k
    if not np.any(d22):
        return k
    e = np.linalg.inv(np.eye(dk.shape[0]) + dk @ d22)
    return (ak - bk @ d22 @ e @ ck, bk @ (np.eye(d22.shape[0]) - d22 @ e @ dk), e @ ck,
            e @ dk)


def inverse(sys: control.StateSpace) -> control.StateSpace:
    """Inverse of a biproper system ``(A, B, C, D)`` with invertible ``D``:
    ``(A - B D^-1 C, B D^-1, -D^-1 C, D^-1)``."""
    a, b, c, d = ss_data(sys)
    di = np.linalg.inv(d)
    return make_ss(a - b @ di @ c, b @ di, -di @ c, di, sys.dt)
