"""Full-information solver of disturbance-feedforward plants (``y = w``, ``P22 = 0``).

The preview feedforward plant of paper eq. (9) with the weight commuted measures the
reference itself, so the controller can run an exact copy of the plant and the
output-feedback optimum equals the full-information one: one discrete Riccati equation
per level (docs "How hinfsyn works", trap 8), inside the verified gamma search.
"""

from __future__ import annotations

from collections.abc import Callable

import control
import numpy as np
import scipy.linalg as sla

from ..errors import SolverError
from ..lti import balance_scaling, make_ss, p11_peak, spectral_bound, ss_data
from .norms import hinf_norm
from .riccati import dare
from .search import LevelOutcome, verified_search

__all__ = ["FullInformation"]


def open_loop_cost_scale(A: np.ndarray, Q: np.ndarray) -> np.ndarray | None:
    """Per-state open-loop cost ``sqrt(diag(W_o))``, ``W_o = A' W_o A + Q`` (``u = w = 0``).

    The rounding floor of a computed Riccati solution ``X`` (:func:`x_psd`): ``X`` is the
    open-loop cost ``W_o`` less what the controls recover, so in state ``i`` it is known
    only to about ``eps W_o[i, i]``. ``None`` if ``A`` is not stable (no ``W_o``).
    """
    if A.shape[0] == 0 or spectral_bound(A, True) >= 1.0:
        return None
    try:
        Wo = sla.solve_discrete_lyapunov(A.T, Q)
    except (np.linalg.LinAlgError, ValueError):
        return None
    w = np.diag(Wo)
    if not np.all(np.isfinite(w)) or w.max() <= 0.0:
        return None
    return np.sqrt(np.maximum(w, 1e-300 * w.max()))


#: Most negative eigenvalue of ``X`` in open-loop cost units (:func:`x_psd`) read as rounding.
X_PSD_RTOL = 1e-9


def x_psd(X: np.ndarray, x_scale: float, cost_scale: np.ndarray | None) -> tuple[bool, float]:
    """Whether a computed Riccati solution ``X`` is positive semidefinite to rounding.

    Two scales, either of which may pass ``X``:

    * the global one (``min eig X >= -1e-6 max(|eig X|, x_scale)``; ``X ~ 0`` is legitimate,
      exact tracking, so ``x_scale`` is a cost scale, not ``||X||``);
    * per state, in units of the open-loop cost ``d = sqrt(diag(W_o))``
      (:func:`open_loop_cost_scale`): ``min eig (D^-1 X D^-1) >= -X_PSD_RTOL``. A
      reference state whose open-loop cost ``W_o`` is huge (a reference weight with a
      large low-frequency boost) but which the controls nearly cancel (near-exact
      tracking, ``X`` small there) carries an absolute rounding error of ``eps W_o``
      in ``X``, far above ``||X||`` relative but at rounding level in these units.

    Parameters
    ----------
    X : numpy.ndarray
        Symmetric Riccati solution.
    x_scale : float
        Absolute cost scale of the global test.
    cost_scale : numpy.ndarray or None
        ``sqrt(diag(W_o))`` per state, or ``None`` (global test only).

    Returns
    -------
    ok : bool
    ev_min : float
        Smallest eigenvalue of ``X`` (for messages).
    """
    ev = np.linalg.eigvalsh(X)
    if not np.all(np.isfinite(ev)):
        return False, float("nan")
    if ev.size == 0 or ev.min() >= -1e-6 * max(float(np.abs(ev).max()), x_scale, 1e-300):
        return True, float(ev.min()) if ev.size else 0.0
    if cost_scale is None:
        return False, float(ev.min())
    evn = np.linalg.eigvalsh(X / cost_scale[:, None] / cost_scale[None, :])
    return bool(evn.min() >= -X_PSD_RTOL), float(ev.min())


def _leading_markov(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                    rtol: float = 1e-9) -> tuple[int, np.ndarray]:
    """First Markov parameter ``C A^(k-1) B`` (``D`` for ``k = 0``) of full column rank.

    Returns ``(k, M_k)``; ``k > 0`` is a singular (``D = 0``) control path.
    """
    marks, M = [D], B
    for _ in range(A.shape[0]):
        marks.append(C @ M)
        M = A @ M
    scale = max(np.abs(m).max() for m in marks)
    for k, m in enumerate(marks):
        sv = np.linalg.svd(m, compute_uv=False)
        if sv.size == m.shape[1] and sv[-1] > rtol * scale:
            return k, m
    raise SolverError("fast: no Markov parameter of the control path has full column rank, "
                      "so the full-information Riccati does not apply; use method='lmi'")


class FullInformation:
    """Disturbance-feedforward optimum via full information, one Riccati per gamma.

    The plant has ``y = w`` and ``P22 = 0``, so the controller can run an exact copy of
    the plant and the output-feedback optimum equals the full-information one (paper
    eq. 9 with the weight commuted). Each gamma is tested by the discrete FI Riccati
    equation (Stoorvogel 1992; Green & Limebeer 1995, ch. 11)
    ``X = A'XA + C'C - (A'XB + C'D) H^{-1} (B'XA + D'C)``,
    ``H = D'D - diag(gamma^2 I, 0) + B'XB``: feasible iff a stabilising
    ``X >= 0`` exists with ``H_uu > 0`` and ``H_ww - H_wu H_uu^{-1} H_uw < 0``;
    the controller is ``u = -H_uu^{-1} ((B2'XA + D12'C1) x + H_uw w)`` run on an
    exact copy of the plant.

    ``H_uu = D12'D12 + B2'XB2`` is what must be invertible, not ``D12'D12``: with
    ``tau`` at least the relative degree ``r`` of the control path (the advance
    of :func:`spatial_hinf.plant.tracking_plant`) ``D12`` has full column rank;
    with ``tau < r`` the path has ``delay = r - tau`` samples (``D12 = 0``) and
    ``B2'XB2 >= M'M > 0`` for the leading Markov parameter ``M = C1 A^(delay-1) B2``
    (``X >= C1'C1 + A'XA``). The controls are whitened by ``M`` (``D12`` itself
    when ``delay = 0``); the singular case is solved regularised (:meth:`solve`).
    """

    def __init__(self, S: control.StateSpace, nmeas: int, ncon: int) -> None:
        self.S = S
        nw, nu, nz = S.ninputs - ncon, ncon, S.noutputs - nmeas
        self.nw, self.nu, self.nz = nw, nu, nz
        self.Ts = float(S.dt)
        A = np.asarray(S.A, dtype=float)
        B1, B2 = S.B[:, :nw], S.B[:, nw:]
        C1, D11, D12 = S.C[:nz], S.D[:nz, :nw], S.D[:nz, nw:]
        self.delay, lead = _leading_markov(A, B2, C1, D12)
        _, sv, Vt = np.linalg.svd(lead, full_matrices=False)
        # whitened controls: lead @ Tu (D12 @ Tu when delay = 0) has orthonormal columns
        self.Tu = Vt.T / sv
        B2, D12 = B2 @ self.Tu, D12 @ self.Tu
        self.sc = sc = balance_scaling(A, np.hstack([B1, B2]), C1)
        self.A = A * sc[None, :] / sc[:, None]
        self.B1, self.B2, self.C1 = B1 / sc[:, None], B2 / sc[:, None], C1 * sc[None, :]
        self.D11, self.D12 = D11, D12
        self.Bb, self.Db = np.hstack([self.B1, self.B2]), np.hstack([D11, D12])
        self.Q0, self.S0 = self.C1.T @ self.C1, self.C1.T @ self.Db
        self.x_scale = 1e-6 * np.linalg.norm(self.Q0, 2) / max(
            1.0 - spectral_bound(self.A, True), 1e-12)
        self.cost_scale = open_loop_cost_scale(self.A, self.Q0)
        # lower bound ||P_perp D11||: the part of D11 no feedthrough of u can reach
        if self.delay == 0:
            Pperp = np.eye(nz) - D12 @ D12.T
        else:  # D12 = 0 up to what the leading Markov parameter calls negligible
            U, s12, _ = np.linalg.svd(D12, full_matrices=False)
            U = U[:, s12 > 1e-9]
            Pperp = np.eye(nz) - U @ U.T
        self.g_min = np.sqrt(max(np.linalg.eigvalsh(D11.T @ Pperp @ D11).max(), 0.0))
        self.why: list[str] = []
        self.eps = 0.0  # regularisation ||[z; eps u]|| of a singular (delay > 0) path

    def limit(self) -> float:
        """The largest of the ``D11`` bound and :func:`pointwise_bound` of the plant (one
        batched solve of its ``n`` states per frequency: meant for small plants)."""
        return max(self.g_min, pointwise_bound(self.A, self.B1, self.B2, self.C1, self.D11,
                                               self.D12))

    def _controller(self, Kx: np.ndarray, Kw: np.ndarray, a: np.ndarray) -> control.StateSpace:
        sc = self.sc
        b = (self.B1 + self.B2 @ Kw) * sc[:, None]
        return make_ss(a * sc[:, None] / sc[None, :], b, (self.Tu @ Kx) / sc[None, :],
                       self.Tu @ Kw, self.Ts)

    def exact_inverse(self) -> control.StateSpace | None:
        """Square control path, invertible ``D12``, stable zeros: ``z = 0`` exactly."""
        if self.nz != self.nu or self.delay > 0:
            return None
        Dinv = np.linalg.inv(self.D12)
        Az = self.A - self.B2 @ Dinv @ self.C1
        if spectral_bound(Az, True) >= 1.0:
            return None
        return self._controller(-Dinv @ self.C1, -Dinv @ self.D11, Az)

    def _gains(self, g: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """FI Riccati test at level ``g``: ``(Kx, Kw, A + B2 Kx)`` (balanced, whitened), or None."""
        nw, nu = self.nw, self.nu
        R = self.Db.T @ self.Db - np.diag(np.r_[np.full(nw, g * g), np.full(nu, -self.eps ** 2)])
        try:
            X = dare(self.A, self.Bb, self.Q0, R, self.S0)
        except (np.linalg.LinAlgError, ValueError) as exc:
            self.why.append(f"are: {exc}")
            return None
        # X ~ 0 is legitimate (exact tracking): judge definiteness against the cost scales
        ok, ev_min = x_psd(X, self.x_scale, self.cost_scale)
        if not ok:
            self.why.append(f"X not psd ({ev_min:.3g} vs {np.linalg.norm(X, 2):.3g})")
            return None
        H = R + self.Bb.T @ X @ self.Bb
        Huu, Huw = H[nw:, nw:], H[nw:, :nw]
        if np.linalg.eigvalsh(Huu).min() <= 0:
            self.why.append("H_uu not positive definite")
            return None
        if np.linalg.eigvalsh(H[:nw, :nw] - Huw.T @ np.linalg.solve(Huu, Huw)).max() >= 0:
            self.why.append("H_ww Schur complement not negative definite")
            return None
        Kx = -np.linalg.solve(Huu, self.B2.T @ X @ self.A + self.D12.T @ self.C1)
        Kw = -np.linalg.solve(Huu, Huw)
        a = self.A + self.B2 @ Kx
        if spectral_bound(a, True) >= 1.0:
            self.why.append("closed loop unstable")
            return None
        return Kx, Kw, a

    def test(self, g: float) -> control.StateSpace | None:
        """The central FI controller at level ``g``, or ``None`` if ``g`` is infeasible."""
        k = self._gains(g)
        return None if k is None else self._controller(*k)

    def achieved(self, Q: control.StateSpace) -> float:
        """Norm of the loop through Q's plant copy, reduced exactly (P22 = 0, y = w)."""
        S, nz, nw = self.S, self.nz, self.nw
        a, b, c, d = ss_data(Q)
        cl = make_ss(a, b, S.C[:nz] + S.D[:nz, nw:] @ c, S.D[:nz, :nw] + S.D[:nz, nw:] @ d,
                     self.Ts)
        return hinf_norm(cl) if spectral_bound(a, True) < 1.0 else np.inf

    #: Regularisations tried on a singular control path (whitened units, where the
    #: leading Markov parameter has unit singular values), largest first.
    EPS = tuple(1e-2 * 10.0 ** (-0.5 * j) for j in range(9))

    def solve(self, gamma_tol: float = 1e-9,
              max_steps: int = 80) -> tuple[control.StateSpace, float, float, int]:
        """The best verified controller: exact inversion, or the verified gamma search.

        Returns ``(Q, achieved, lower, steps)``: ``achieved`` is the recomputed norm
        of the returned controller on the true plant, ``lower`` the largest of the
        ``D11`` bound and the levels the Riccati test rejected (for a singular path:
        for the regularised problem that gave ``Q``; :attr:`eps` is left at its
        ``eps``).

        A regular path (``self.delay == 0``, ``D12`` of full column rank) is solved
        directly. A singular one (preview shorter than the relative degree,
        ``D12 = 0``) is solvable too -- the discrete FI conditions need
        ``D12'D12 + B2'XB2 > 0``, not ``D12'D12 > 0`` (Stoorvogel 1992) -- but its
        central controllers are near-deadbeat and their low-frequency gain, which
        must cancel the reference boost, is set by rounding. It is therefore solved
        regularised, ``z_eps = [z; eps u]`` (``R_uu += eps^2``),
        for the decreasing ``eps`` of :attr:`EPS` until two in a row do not
        improve, and the controller with the smallest norm *on the true plant*
        is kept. Adding an output can only raise the norm, so every level is an
        upper bound on the true problem's, and each controller is verified on
        the true plant (the regularised optimum converges like ``eps^2``).
        """
        Q = self.exact_inverse()
        if Q is not None:
            return Q, 0.0, 0.0, 1
        if self.delay == 0:
            return self._search(gamma_tol, max_steps)
        best, steps, worse = None, 0, 0
        for eps in self.EPS:
            self.eps = eps
            try:
                res = self._search(gamma_tol, max_steps)
            except SolverError:
                res = None
            if res is not None:
                steps += res[3]
                res = (*res, eps)
            if res is not None and (best is None or res[1] < best[1] * (1.0 - 1e-9)):
                best, worse = res, 0
            else:
                worse += 1
                if worse == 2 and best is not None:
                    break
        if best is None:
            raise SolverError("fast: no regularised level passed the full-information "
                              f"Riccati test (last: {self.why[-1] if self.why else '?'}); "
                              "try method='lmi'")
        self.eps = best[4]
        return best[0], best[1], best[2], steps

    def _search(self, gamma_tol: float,
                max_steps: int) -> tuple[control.StateSpace, float, float, int]:
        """The verified gamma search (:func:`~spatial_hinf.synthesis.search.verified_search`)
        on the Riccati test: a level counts only when the central controller it yields
        achieves it (recomputed norm of the exact plant-copy loop); near and below the
        optimum the symplectic pencil is nearly degenerate and the algebraic test alone
        accepts levels below it (docs "How hinfsyn works", trap 7)."""

        def evaluate(g: float) -> LevelOutcome:
            k = self._gains(g)
            if k is None:
                return LevelOutcome(None, np.inf, True, self.why[-1] if self.why else "")
            Q = self._controller(*k)
            nrm = self.achieved(Q)
            return LevelOutcome(Q, nrm, False)

        g0 = 2.0 * p11_peak(self.S, self.nw, self.nz, 64) + 1e-300  # u = 0 achieves ||P11||
        res = verified_search(evaluate, g0, tol=gamma_tol, max_levels=max_steps)
        if res is None:
            raise SolverError("fast: no gamma level passed the full-information Riccati test "
                              f"(last: {self.why[-1] if self.why else '?'}); try method='lmi'")
        # with no level rejected below the result, only the D11 bound is justified
        lo = max(self.g_min, res.lower or 0.0)
        return res.controller, res.norm, lo, res.levels


def pointwise_bound(a: np.ndarray, bw: np.ndarray, bu: np.ndarray, c: np.ndarray,
                    dw: np.ndarray, du: np.ndarray) -> float:
    """``sup_w min_V ||P11 + P12 V||`` of the discrete plant ``z = P11 w + P12 u``
    (``P1j = c (zI - a)^-1 bj + dj``): a lower bound on the norm of every loop
    ``P11 + P12 Q``, whatever ``Q`` sees of ``w`` (preview included).

    At each frequency ``(P11 + P12 V)^H (P11 + P12 V) >= P11^H Pi P11`` with ``Pi`` the
    projector onto the orthogonal complement of the range of ``P12`` (equality at
    ``V = -P12^+ P11``), so every evaluated frequency gives a valid bound; the largest
    values of a grid are polished (:func:`polished_max`). ``0`` when ``P12`` has at least
    as many columns as rows. An orthonormal basis of a range that contains that of
    ``P12`` (``P12`` nearly rank deficient) only lowers the value.
    """
    m, nz = bw.shape[1], c.shape[0]
    if bu.shape[1] >= nz:
        return 0.0
    bb, dd = np.hstack([bw, bu]), np.hstack([dw, du])
    eye = np.eye(a.shape[0])

    def values(w: np.ndarray, exact: bool = False) -> np.ndarray:
        z = np.exp(1j * np.asarray(w, dtype=float))
        F = c @ np.linalg.solve(z[:, None, None] * eye - a, bb) + dd
        U = np.linalg.qr(F[:, :, m:])[0]
        R = F[:, :, :m] - U @ (U.conj().transpose(0, 2, 1) @ F[:, :, :m])
        if m == 1:
            return np.sqrt(np.sum(np.abs(R[:, :, 0]) ** 2, axis=1))
        return np.linalg.norm(R, 2, axis=(1, 2))

    return polished_max(values, 512)


def polished_max(values: Callable[..., np.ndarray], K: int) -> float:
    """Largest of ``values(w)`` over ``[0, pi]``, found on a grid and polished.

    The grid is uniform with ``K + 1`` points and logarithmic (48 points) from ``1e-7`` up
    to its first step (slow poles near ``z = 1``). The three largest points are zoomed in
    on, 8 sub-steps at a time, to ``1e-10`` rad/sample, and ``values(w, exact=True)`` is
    evaluated there. The result is a value attained at a frequency.
    """
    w = np.r_[np.linspace(0.0, np.pi, K + 1), np.logspace(-7, np.log10(np.pi / K), 48)]
    val = np.r_[values(w[:K + 1]), values(w[K + 1:])]
    centres, half = w[np.argsort(val)[::-1][:3]], np.pi / K
    sub = np.linspace(-1.0, 1.0, 17)
    while half > 1e-10:
        pts = np.clip(centres[:, None] + half * sub[None, :], 0.0, np.pi)
        v = values(pts.ravel()).reshape(pts.shape)
        centres, half = pts[np.arange(len(centres)), v.argmax(axis=1)], half / 8.0
    return float(np.max(values(centres, exact=True)))
