"""Global and local preview H-infinity feedforward (paper Sec. 4-5, eqs. 5-9).

The design minimises ``||W_e C_perf (E_ref z^-tau - N Q) W_r0||_inf`` over stable
``Q`` and returns ``K = M Q`` (DESIGN.md section 7), where ``G_eta = N M^{-1}``:

* global (paper Sec. 4): ``C_perf = Lt`` with ``Lt^T Lt = Upsilon`` (Lemma 1,
  eq. 6), ``E_ref = Lt E_0`` -- the weighted spatial induced norm of eq. (7);
* local (paper Sec. 5.2): ``C_perf = L(rho_bar)`` at the 4 local sensors,
  ``E_ref = I_4``, ``W_r = f_1 I_4``, ``W_e = I_4``.

Three solvers give the same optimum: ``"lmi"`` and ``"riccati"`` through the
generic output-feedback engine :func:`spatial_hinf.hinfsyn`, and ``"fast"``,
which exploits that the measurement is the reference itself (``y = w``, a
disturbance-feedforward problem): the optimum equals the full-information one,
found with one algebraic Riccati equation per gamma level.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from ._files import atomic_write, digest, output_path, read_npz
from ._validate import as_array, as_points, check_positive, fail
from .errors import CertificateError, SolverError
from .modal import ModalModel
from .plant import (
    GeneralizedPlant,
    _discrete_weight,
    _rigid_feedback,
    coprime_factors,
    design_model,
    lowpass2,
    reference_weight,
    tf_ss,
    tracking_plant,
)
from .synthesis import hinf_norm, hinfsyn
from .synthesis._common import (
    bilinear_c2d,
    make_ss,
    partition,
    plant_copy_loop,
    spectral_bound,
    ss_data,
)
from .synthesis.result import Certificate
from .synthesis.riccati import WarmNorm, verified_level_search

__all__ = [
    "FeedforwardDesign",
    "default_reference_weight",
    "design_global_feedforward",
    "design_local_feedforward",
    "load_design",
]

#: Paper Sec. 5.2: ``W_e = diag(20, 20, 20, 20, 1, ...)``.
PAPER_WE_HEAD = 20.0


#: Default boost ``((s + 2 pi f_boost)/(s + 2 pi f_low))^order``: DC gain 1e6 (DESIGN.md).
DEFAULT_BOOST = (300.0, 0.3, 2)


def default_reference_weight() -> control.StateSpace:
    """The default ``W_r0``: 1 kHz low-pass times ``((s + 2pi 300)/(s + 2pi 0.3))^2``.

    DC gain 1e6. DESIGN.md section 7, trap 4: the literal paper weight ``f_1``
    (:func:`spatial_hinf.plant.lowpass2`) leaves low frequencies unconstrained and
    accepts a percent-level static error; this boost forces accurate low-frequency
    tracking (paper Sec. 4.2: shape ``f_i`` like the reference spectrum).

    When ``W_r0`` is left at its default, the designs keep the boost ``b`` out of
    the control path exactly (``Q = b^{-1} Q'``, see
    :func:`spatial_hinf.plant.tracking_plant`); passing this filter explicitly
    puts it on both paths, which conditions the Riccati equations far worse.

    Returns
    -------
    control.StateSpace
        Continuous-time SISO weight.
    """
    return reference_weight(1000.0, *DEFAULT_BOOST)


def _inverse(sys: control.StateSpace) -> control.StateSpace:
    """Inverse of a biproper system ``(A, B, C, D)`` with invertible ``D``."""
    a, b, c, d = ss_data(sys)
    di = np.linalg.inv(d)
    return make_ss(a - b @ di @ c, b @ di, -di @ c, di, sys.dt)


def _weights(W_r0: Any, paper_weights: bool, Ts: float) -> tuple[Any, Any, Any]:
    """``(W_f, W_u, prefilter)`` in discrete time for the tracking plant."""
    if W_r0 is not None:
        return _discrete_weight("W_r0", W_r0, Ts, siso=True), None, None
    lp = control.sample_system(lowpass2(1000.0), Ts, method="zoh")
    if paper_weights:
        return lp, None, None
    fb, fl, order = DEFAULT_BOOST
    boost = tf_ss([1.0, 2 * np.pi * fb], [1.0, 2 * np.pi * fl])
    # Tustin keeps the boost biproper and minimum phase, so b^-1 is stable
    bd = make_ss(*bilinear_c2d(*ss_data(boost), scale=2.0 / Ts), Ts)
    b = bd
    for _ in range(order - 1):
        b = b * bd
    return lp * b, lp, _inverse(b)


def _dlsim(sys: control.StateSpace, u: np.ndarray) -> np.ndarray:
    """Simulate a discrete state-space system from rest; ``u`` is ``(n_samples, n_in)``."""
    A, B, C, D = ss_data(sys)
    x = np.zeros(A.shape[0])
    y = np.empty((u.shape[0], C.shape[0]))
    Bu = u @ B.T
    Du = u @ D.T
    for k in range(u.shape[0]):
        y[k] = C @ x + Du[k]
        x = A @ x + Bu[k]
    return y


def _dc_gain(sys: control.StateSpace) -> np.ndarray:
    A, B, C, D = ss_data(sys)
    if A.size == 0:
        return D
    return C @ np.linalg.solve(np.eye(A.shape[0]) - A, B) + D


def _spectral_radius(a: np.ndarray) -> float:
    return spectral_bound(np.asarray(a, dtype=float), True)


# ------------------------------------------------------------------ fast path
def _dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
          S: np.ndarray) -> np.ndarray:
    """Stabilising solution of the discrete ARE with indefinite ``R``.

    ``X = A'XA - (A'XB + S)(R + B'XB)^{-1}(B'XA + S') + Q`` from the deflating
    subspace of the extended symplectic pencil (Van Dooren 1981), ordered by QZ.
    Unlike :func:`scipy.linalg.solve_discrete_are` it accepts stable eigenvalues
    close to the unit circle -- the lightly damped transmission zeros of a
    square collocated plant put them there; genuine unit-circle eigenvalues
    still raise.
    """
    n, m = B.shape
    H = np.block([[A, np.zeros((n, n)), B], [-Q, np.eye(n), -S], [S.T, np.zeros((m, n)), R]])
    J = np.block([[np.eye(n), np.zeros((n, n + m))],
                  [np.zeros((n, n)), A.T, np.zeros((n, m))],
                  [np.zeros((m, n)), -B.T, np.zeros((m, m))]])
    q, _ = np.linalg.qr(H[:, -m:], mode="complete")
    H = q[:, m:].T @ H[:, :2 * n]
    J = q[:, m:].T @ J[:, :2 * n]
    try:
        _, _, alpha, beta, _, Z = sla.ordqz(H, J, sort="iuc", output="real")
    except ValueError:
        # the real reordering can fail to swap nearly equal 2x2 blocks; the complex
        # Schur form swaps 1x1 blocks, which always succeeds in practice
        _, _, alpha, beta, _, Z = sla.ordqz(H, J, sort="iuc", output="complex")
    lam = np.abs(alpha) / np.maximum(np.abs(beta), 1e-300)
    # Exactly n eigenvalues must lie inside the unit circle. Eigenvalues very close to
    # it are not rejected here: the caller verifies every controller it builds, which
    # is the reliable test near the optimum (DESIGN.md section 7, trap 7).
    if int(np.sum(lam < 1.0)) != n:
        raise np.linalg.LinAlgError("symplectic pencil has eigenvalues on the unit circle")
    U11, U21 = Z[:n, :n], Z[n:, :n]
    X = np.linalg.solve(U11.T, U21.T).T
    if np.iscomplexobj(X):
        X = X.real
    return 0.5 * (X + X.T)


def _open_loop_cost_scale(A: np.ndarray, Q: np.ndarray) -> np.ndarray | None:
    """Per-state open-loop cost ``sqrt(diag(W_o))``, ``W_o = A' W_o A + Q`` (``u = w = 0``).

    The rounding floor of a computed Riccati solution ``X`` (:func:`_x_psd`): ``X`` is the
    open-loop cost ``W_o`` less what the controls recover, so in state ``i`` it is known
    only to about ``eps W_o[i, i]``. ``None`` if ``A`` is not stable (no ``W_o``).
    """
    if A.shape[0] == 0 or _spectral_radius(A) >= 1.0:
        return None
    try:
        Wo = sla.solve_discrete_lyapunov(A.T, Q)
    except (np.linalg.LinAlgError, ValueError):
        return None
    w = np.diag(Wo)
    if not np.all(np.isfinite(w)) or w.max() <= 0.0:
        return None
    return np.sqrt(np.maximum(w, 1e-300 * w.max()))


#: Most negative eigenvalue of ``X`` in open-loop cost units (:func:`_x_psd`) read as rounding.
X_PSD_RTOL = 1e-9


def _x_psd(X: np.ndarray, x_scale: float, cost_scale: np.ndarray | None) -> tuple[bool, float]:
    """Whether a computed Riccati solution ``X`` is positive semidefinite to rounding.

    Two scales, either of which may pass ``X``:

    * the global one (``min eig X >= -1e-6 max(|eig X|, x_scale)``; ``X ~ 0`` is legitimate,
      exact tracking, so ``x_scale`` is a cost scale, not ``||X||``);
    * per state, in units of the open-loop cost ``d = sqrt(diag(W_o))``
      (:func:`_open_loop_cost_scale`): ``min eig (D^-1 X D^-1) >= -X_PSD_RTOL``. A
      reference state whose open-loop cost is huge (the 1e6 boost of ``W_f``:
      ``W_o ~ 5e10`` on the wafer-stage plant) but which the controls nearly cancel
      (8 actuators, 9 modes: near-exact tracking, ``X ~ 1e-6`` there) carries an
      absolute rounding error of ``eps W_o ~ 1e-5`` in ``X`` -- measured
      ``-5.7e-6`` (of ``||X|| = 0.12``) at every level from 1e-3 to 1e11, i.e.
      ``-5e-16`` in these units. The global test rejected all of them.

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


def _balance_system(A: np.ndarray, B: np.ndarray, C: np.ndarray,
                    max_sweeps: int = 100) -> np.ndarray:
    """State scaling ``sc`` (powers of 2) balancing ``[[A, B], [C, 0]]`` (SLICOT TB01ID).

    ``diag(sc)^-1 A diag(sc)``, ``diag(sc)^-1 B`` and ``C diag(sc)`` make, per state,
    the row norm (of ``A`` without the diagonal, and ``B``) and the column norm (of
    ``A`` without the diagonal, and ``C``) nearly equal. Exact (a diagonal
    similarity in powers of 2). Balancing ``A`` alone -- the scaling used before,
    which added the ``B``/``C`` magnitudes on the diagonal, where balancing ignores
    them -- left the whitened ``B2`` (norm ~5e5) and ``C1`` (~2e8) unscaled at
    ``tau = 2``: the symplectic pencil lost its ``(lambda, 1/lambda)`` pairing and
    the test found no level at all (the "BLAS-dependent" ``tau = 2``); balanced
    here, every matrix of the pencil is O(1-10) and ``tau = 2`` gives the same
    optimum as ``tau >= 3`` to 1e-13, robust to 1e-13 perturbations of the plant.
    """
    Aa, Ba, Ca = np.abs(A), np.abs(B), np.abs(C)
    n = Aa.shape[0]
    np.fill_diagonal(Aa, 0.0)
    sc = np.ones(n)
    for _ in range(max_sweeps):
        done = True
        for i in range(n):
            c = Aa[:, i].sum() + Ca[:, i].sum()
            r = Aa[i, :].sum() + Ba[i, :].sum()
            if c == 0.0 or r == 0.0:
                continue
            f = 2.0 ** np.round(0.5 * np.log2(r / c))
            if f == 1.0 or (c * f + r / f) >= 0.95 * (c + r):
                continue
            done = False
            sc[i] *= f
            Aa[:, i] *= f
            Ca[:, i] *= f
            Aa[i, :] /= f
            Ba[i, :] /= f
        if done:
            break
    return sc


class _FullInformation:
    """Disturbance-feedforward optimum via full information, one Riccati per gamma.

    The plant has ``y = w`` and ``P22 = 0`` (DESIGN.md section 7, last
    paragraph), so the controller can run an exact copy of the plant and the
    output-feedback optimum equals the full-information one (paper eq. 9 with
    the weight commuted). Each gamma is tested by the discrete FI Riccati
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

    def __init__(self, P: GeneralizedPlant) -> None:
        S = P.sys
        self.P, self.S = P, S
        nw, nu, nz = P.n_w, P.ncon, P.n_z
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
        self.sc = sc = _balance_system(A, np.hstack([B1, B2]), C1)
        self.A = A * sc[None, :] / sc[:, None]
        self.B1, self.B2, self.C1 = B1 / sc[:, None], B2 / sc[:, None], C1 * sc[None, :]
        self.D11, self.D12 = D11, D12
        self.Bb, self.Db = np.hstack([self.B1, self.B2]), np.hstack([D11, D12])
        self.Q0, self.S0 = self.C1.T @ self.C1, self.C1.T @ self.Db
        self.x_scale = 1e-6 * np.linalg.norm(self.Q0, 2) / max(
            1.0 - _spectral_radius(self.A), 1e-12)
        self.cost_scale = _open_loop_cost_scale(self.A, self.Q0)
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
        if _spectral_radius(Az) >= 1.0:
            return None
        return self._controller(-Dinv @ self.C1, -Dinv @ self.D11, Az)

    def _gains(self, g: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """FI Riccati test at level ``g``: ``(Kx, Kw, A + B2 Kx)`` (balanced, whitened), or None."""
        nw, nu = self.nw, self.nu
        R = self.Db.T @ self.Db - np.diag(np.r_[np.full(nw, g * g), np.full(nu, -self.eps ** 2)])
        try:
            X = _dare(self.A, self.Bb, self.Q0, R, self.S0)
        except (np.linalg.LinAlgError, ValueError) as exc:
            self.why.append(f"are: {exc}")
            return None
        # X ~ 0 is legitimate (exact tracking): judge definiteness against the cost scales
        ok, ev_min = _x_psd(X, self.x_scale, self.cost_scale)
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
        if _spectral_radius(a) >= 1.0:
            self.why.append("closed loop unstable")
            return None
        return Kx, Kw, a

    def test(self, g: float) -> control.StateSpace | None:
        """The central FI controller at level ``g``, or ``None`` if ``g`` is infeasible."""
        k = self._gains(g)
        return None if k is None else self._controller(*k)

    def _ranking_norm(self, Kx: np.ndarray, Kw: np.ndarray, a: np.ndarray,
                   norm: WarmNorm) -> float:
        """Norm of the loop through the controller's plant copy, on the true plant.

        With ``y = w`` and ``P22 = 0`` the copy's error states are uncontrollable and the
        loop is ``(A + B2 Kx, B1 + B2 Kw, C1 + D12 Kx, D11 + D12 Kw)`` exactly (here in
        the balanced, whitened coordinates; the norm does not depend on them). Without
        the ``eps u`` output of a regularised problem. No python-control objects: this
        ranks the levels of the search, :meth:`achieved` recomputes the returned one.
        """
        return norm(a, self.B1 + self.B2 @ Kw, self.C1 + self.D12 @ Kx,
                    self.D11 + self.D12 @ Kw)

    def achieved(self, Q: control.StateSpace) -> float:
        """Norm of the loop through Q's plant copy, reduced exactly (P22 = 0, y = w)."""
        S, nz, nw = self.S, self.nz, self.nw
        a, b, c, d = ss_data(Q)
        cl = make_ss(a, b, S.C[:nz] + S.D[:nz, nw:] @ c, S.D[:nz, :nw] + S.D[:nz, nw:] @ d,
                     self.Ts)
        return hinf_norm(cl) if _spectral_radius(a) < 1.0 else np.inf

    #: Regularisations tried on a singular control path (whitened units, where the
    #: leading Markov parameter has unit singular values), largest first.
    EPS = tuple(1e-2 * 10.0 ** (-0.5 * j) for j in range(9))

    def solve(self, gamma_tol: float = 1e-7,
              max_steps: int = 80) -> tuple[control.StateSpace, float, float, int]:
        """The best verified controller: exact inversion, or the verified gamma search.

        Returns ``(Q, achieved, lower, steps)``: ``achieved`` is the recomputed norm
        of the returned controller on the true plant, ``lower`` the largest level
        the Riccati test rejected (for a singular path: for the regularised
        problem that gave ``Q``; :attr:`eps` is left at its ``eps``).

        A regular path (``self.delay == 0``, ``D12`` of full column rank) is solved
        directly. A singular one (preview shorter than the relative degree,
        ``D12 = 0``) is solvable too -- the discrete FI conditions need
        ``D12'D12 + B2'XB2 > 0``, not ``D12'D12 > 0`` (Stoorvogel 1992) -- but its
        central controllers are near-deadbeat and their low-frequency gain, which
        must cancel the 1e6 reference boost, is set by rounding (measured at
        tau = 1: the achieved norm of the central controller at a fixed level
        scatters by 5e-4 under 1e-13 perturbations of the plant). It is
        therefore solved regularised, ``z_eps = [z; eps u]`` (``R_uu += eps^2``),
        for the decreasing ``eps`` of :attr:`EPS` until two in a row do not
        improve, and the controller with the smallest norm *on the true plant*
        is kept. Adding an output can only raise the norm, so every level is an
        upper bound on the true problem's, and each controller is verified on
        the true plant (measured: the regularised optimum converges like
        ``eps^2`` down to a ~1e-5 relative noise floor).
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

    #: Relative offsets below the final bracket tried when the best controller came
    #: from an accepted level (:func:`~spatial_hinf.synthesis.riccati.verified_level_search`).
    POLISH = (1e-6, 1e-5, 1e-4, 1e-3)

    def _search(self, gamma_tol: float,
                max_steps: int) -> tuple[control.StateSpace, float, float, int]:
        """Verified level search on the Riccati test; the best verified controller.

        A level counts as feasible only when verified: the Riccati test passes AND the
        central controller it yields achieves the level (recomputed norm). Near and
        below the optimum the symplectic pencil is nearly degenerate and the algebraic
        test alone accepts levels far below the optimum (measured: 1.69 passed for an
        optimum of 2.94, its controller achieving 3.20) -- DESIGN.md section 7, trap 7.
        Just below the optimum, where the test still passes, the central controller's
        norm is closest to it (measured on the wafer-stage plant: ``+8 d^2`` relative
        at ``(1 - d)`` times the optimum, against ``+0.36 d`` at ``(1 + d)``), so the
        search keeps the smallest norm of every controller it built and, if that came
        from an accepted level, also tries levels just below the final bracket
        (:attr:`POLISH`; this replaces a 32-level golden-section scan of the edge).
        The levels are chosen by a safeguarded root search on the achieved norms
        (:func:`~spatial_hinf.synthesis.riccati.verified_level_search`).
        """
        warm = WarmNorm()

        def evaluate(g: float):
            k = self._gains(g)
            return None if k is None else (self._ranking_norm(*k, warm), k)

        g0 = 2.0 * _p11_scale(self.P, 64) + 1e-300  # u = 0 is admissible: ||P11|| is feasible
        res = verified_level_search(evaluate, g0, gamma_tol=gamma_tol, max_steps=max_steps,
                                    max_grow=8, polish=self.POLISH)
        if res is None:
            raise SolverError("fast: no gamma level passed the full-information Riccati test "
                              f"(last: {self.why[-1] if self.why else '?'}); try method='lmi'")
        _, k, lo, steps = res
        lo = max(self.g_min, g0 * 1e-9) if lo is None else lo
        Q = self._controller(*k)
        # recomputed by hinf_norm in the plant's coordinates, as the certificate does
        return Q, self.achieved(Q), lo, steps


# ----------------------------------------------------------------- the design
@dataclass(frozen=True)
class FeedforwardDesign:
    """A certified preview feedforward controller (paper Sec. 4.2, eq. 9).

    Attributes
    ----------
    kind : str
        ``"global"`` or ``"local"``.
    K : control.StateSpace
        Discrete controller from the reference ``r_0`` fed ``tau`` samples ahead
        to the actuator forces, ``K = M Q`` (for analysis and export; run it with
        :meth:`apply`, which keeps the cascade).
    Q : control.StateSpace
        The designed stable parameter ``Q'`` (inputs: the plant's measurement ``w``).
    M : control.StateSpace
        The coprime factor (``K = M Q``).
    prefilter : control.StateSpace or None
        ``b^{-1}`` of the default weight split (``Q = Q' b^{-1}``), per channel.
    input_map : numpy.ndarray
        Reference ``r_0`` to the plant's ``w`` (identity globally, ``L_bar`` rows
        of the reference modes locally).
    gamma : float
        Certified ``||T_w||_inf`` (independently recomputed).
    certificate : Certificate
        Closed-loop spectral radius, recomputed norm, claimed bound.
    dc_error : float
        Relative DC tracking error ``||E_ref - C_perf N(1) Q(1)|| / ||E_ref||``.
    plant : GeneralizedPlant
        The plant the design solved.
    tau : int
        Preview in samples.
    Ts : float
        Sample time.
    half_sample : bool
        Feed the reference ``tau + 1/2`` samples ahead (sampling zeros cancelled,
        DESIGN.md section 7, trap 5).
    method, status : str
        Solver used and its status (``"fast"``: ``"converged"``, or
        ``"converged_regularised"`` when ``tau`` is below the relative degree of
        the control path, see :func:`design_global_feedforward`).
    wall_time : float
        Seconds spent in the synthesis.
    settings : dict
        The options that produced the design (JSON-serialisable).
    """

    kind: str
    K: control.StateSpace
    Q: control.StateSpace
    M: control.StateSpace
    prefilter: control.StateSpace | None
    input_map: np.ndarray
    gamma: float
    certificate: Certificate
    dc_error: float
    plant: GeneralizedPlant
    tau: int
    Ts: float
    half_sample: bool
    method: str
    status: str
    wall_time: float
    settings: dict = field(default_factory=dict)

    def reference_ahead(self, r: np.ndarray) -> np.ndarray:
        """The reference shifted ``tau`` (+1/2) samples ahead, held at its last value.

        Parameters
        ----------
        r : array_like, shape (n_samples,) or (n_samples, n_ref)
            Reference ``r_z(k Ts)``.

        Returns
        -------
        numpy.ndarray, shape (n_samples, n_ref)

        Raises
        ------
        InputError
            On a wrong number of reference channels or non-finite values.
        """
        r = as_array("r", r, ndim=(1, 2))
        r2 = r[:, None] if r.ndim == 1 else r
        if r2.shape[0] == 0:
            raise fail("r", "at least one sample of the reference", "0 samples")
        if r2.shape[1] != self.input_map.shape[1]:
            raise fail("r", f"{self.input_map.shape[1]} reference channel(s)", r2.shape[1])
        k = np.arange(r2.shape[0]) + self.tau + (0.5 if self.half_sample else 0.0)
        idx = np.arange(r2.shape[0])
        return np.column_stack([np.interp(k, idx, r2[:, j]) for j in range(r2.shape[1])])

    def apply(self, r: np.ndarray) -> np.ndarray:
        """Actuator forces for a reference, run as the cascade ``b^-1 -> Q -> M`` (trap 6).

        Parameters
        ----------
        r : array_like, shape (n_samples,) or (n_samples, n_ref)
            Reference ``r_z(k Ts)`` on the sample grid (the preview shift is
            applied here: the controller sees ``r(k + tau (+1/2))``).

        Returns
        -------
        numpy.ndarray, shape (n_samples, n_u)
        """
        w = self.reference_ahead(r) @ self.input_map.T
        if self.prefilter is not None:
            w = _dlsim(self.prefilter, w)
        return _dlsim(self.M, _dlsim(self.Q, w))

    def _arrays_and_header(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Every stored field: the arrays and the JSON header (before digests)."""
        arrays: dict[str, np.ndarray] = {}
        systems = [("Q", self.Q), ("M", self.M), ("K", self.K), ("P", self.plant.sys)]
        if self.prefilter is not None:
            systems.append(("prefilter", self.prefilter))
        for name, sys in systems:
            for part, m in zip("ABCD", ss_data(sys), strict=True):
                arrays[f"{name}_{part}"] = np.ascontiguousarray(m, dtype=float)
        arrays["input_map"] = np.ascontiguousarray(self.input_map, dtype=float)
        header = {
            "format": DESIGN_FORMAT, "kind": self.kind, "tau": self.tau,
            "Ts": self.Ts, "half_sample": self.half_sample, "method": self.method,
            "status": self.status, "gamma": self.gamma, "dc_error": self.dc_error,
            "wall_time": self.wall_time, "nmeas": self.plant.nmeas, "ncon": self.plant.ncon,
            "certificate": {k: getattr(self.certificate, k) for k in
                            ("spectral_bound", "stable", "norm", "gamma_claimed", "tol",
                             "lmi_residual")},
            "settings": self.settings,
        }
        # the header as it reads back (tuples become lists), so its digests are reproducible
        return arrays, json.loads(json.dumps(header))

    def save(self, path: str | os.PathLike) -> Path:
        """Write controller, plant, settings and certificate to one ``.npz`` file.

        The file holds plain arrays (``Q_A``, ..., ``M_D``, ``K_A``, ..., ``P_A``, ...)
        and a JSON header, so a real-time implementation can read it without
        this library. The header carries a SHA-256 digest of every stored field
        (each array's dtype, shape and bytes; each header entry's JSON), which
        :func:`load_design` checks: it detects damage and edits of the file, not a
        deliberate forgery that recomputes the digests (the controller is then still
        re-certified). Written atomically.

        Parameters
        ----------
        path : path-like
            Target file; ``.npz`` is appended if missing.

        Returns
        -------
        pathlib.Path

        Raises
        ------
        InputError
            On an empty name or a missing / unwritable directory.
        """
        path = output_path("path", path, ".npz")
        arrays, header = self._arrays_and_header()
        header["digests"] = {"arrays": {k: digest(v) for k, v in arrays.items()},
                             "header": {k: digest(v) for k, v in header.items()}}
        return atomic_write(path, lambda fh: np.savez(fh, header=np.array(json.dumps(header)),
                                                      **arrays))

    def blocks(self) -> list[tuple[str, dict[str, np.ndarray]]]:
        """The discrete blocks :meth:`apply` runs, in order, as ``(name, {A, B, C, D})``.

        ``input_map`` (a static gain, empty ``A``), then ``prefilter`` (if any), ``Q``
        and ``M``; each block's output is the next block's input, and the input of
        the first is the reference shifted by :meth:`reference_ahead`.

        Returns
        -------
        list of (str, dict)
        """
        nw, nr = self.input_map.shape
        out = [("input_map", {"A": np.zeros((0, 0)), "B": np.zeros((0, nr)),
                              "C": np.zeros((nw, 0)), "D": self.input_map.copy()})]
        for name, sys in (("prefilter", self.prefilter), ("Q", self.Q), ("M", self.M)):
            if sys is not None:
                out.append((name, dict(zip("ABCD", (np.array(m, dtype=float)
                                                    for m in ss_data(sys)), strict=True))))
        return out

    def export(self, path: str | os.PathLike, *, r: Any = None) -> Path:
        """Write the controller for a real-time implementation: ``.mat`` or ``.json``.

        The file holds ``Ts``, ``tau``, ``half_sample``, ``order`` (the block names in
        the order they run), one ``{A, B, C, D}`` per block of :meth:`blocks` (discrete
        state space, ``x(k+1) = A x(k) + B u(k)``, ``y(k) = C x(k) + D u(k)``, every
        state zero at ``k = 0``), and a test vector ``test_r`` (reference, samples x
        channels), ``test_u`` (:meth:`apply` of it, samples x actuators) to check an
        implementation sample by sample. The reference each sample is fed to the
        first block is ``r(k + tau)`` (``half_sample``: the mean of ``r(k + tau)`` and
        ``r(k + tau + 1)``), the last sample held beyond the end
        (:meth:`reference_ahead`).

        Parameters
        ----------
        path : path-like
            Target; its suffix (``.mat`` or ``.json``) picks the format.
        r : array_like, optional
            Test reference (default: a unit step at sample 10 plus seeded white noise
            of standard deviation 0.1, 2000 samples, on every reference channel).

        Returns
        -------
        pathlib.Path

        Raises
        ------
        InputError
            On another suffix, an unwritable target or a bad ``r``.
        """
        p = output_path("path", path)
        if p.suffix not in (".mat", ".json"):
            raise fail("path", "a file name ending in .mat or .json", repr(p.name))
        nr = self.input_map.shape[1]
        if r is None:
            rng = np.random.default_rng(0)
            r = (np.arange(2000) >= 10)[:, None] + 0.1 * rng.standard_normal((2000, nr))
        r = as_array("r", r, ndim=(1, 2))
        r = r[:, None] if r.ndim == 1 else r
        u = self.apply(r)
        blocks = self.blocks()
        doc: dict[str, Any] = {"format": "spatial_hinf.FeedforwardExport/1", "kind": self.kind,
                               "Ts": self.Ts, "tau": self.tau, "half_sample": self.half_sample,
                               "gamma": self.gamma, "order": [n for n, _ in blocks]}
        doc.update({n: b for n, b in blocks})
        doc["test_r"], doc["test_u"] = r, u
        if p.suffix == ".mat":
            import scipy.io

            mat = {k: (np.array(v, dtype=object) if isinstance(v, list) else v)
                   for k, v in doc.items()}
            return atomic_write(p, lambda fh: scipy.io.savemat(fh, mat, oned_as="column"))

        def plain(v: Any) -> Any:
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            if isinstance(v, np.ndarray):
                # an explicit shape keeps empty matrices (0 states) unambiguous
                return {"shape": list(v.shape), "data": v.tolist()}
            return v

        text = json.dumps({k: plain(v) for k, v in doc.items()})
        return atomic_write(p, lambda fh: fh.write(text), mode="w")


#: Format tag of design files; version 2 stores a SHA-256 digest of every field.
DESIGN_FORMAT = "spatial_hinf.FeedforwardDesign/2"

_DESIGN_FILE = "a design file written by FeedforwardDesign.save"


def _verify_digests(path: Any, arrays: dict[str, np.ndarray], header: dict[str, Any]) -> None:
    """Refuse a design file whose fields do not match their stored digests (naming them)."""
    if header.get("format") == "spatial_hinf.FeedforwardDesign/1":
        warnings.warn(f"{path}: a version-1 design file has no field digests; only the "
                      "controller's certificate is re-verified. Save it again to add them.",
                      RuntimeWarning, stacklevel=3)
        return
    dig = header.pop("digests", None)
    if (header.get("format") != DESIGN_FORMAT or not isinstance(dig, dict)
            or not isinstance(dig.get("arrays"), dict) or not isinstance(dig.get("header"), dict)):
        raise fail("path", f"{_DESIGN_FILE} (format {DESIGN_FORMAT} with field digests)",
                   f"{path} with format {header.get('format')!r}")
    for kind, stored, fields in (("array", dig["arrays"], arrays),
                                 ("header field", dig["header"], header)):
        for name in sorted(set(stored) | set(fields)):
            if name not in fields:
                raise fail("path", _DESIGN_FILE, f"{path} with {kind} {name!r} missing")
            if name not in stored:
                raise fail("path", _DESIGN_FILE, f"{path} with an unexpected {kind} {name!r}")
            if digest(fields[name]) != stored[name]:
                raise fail("path", f"{_DESIGN_FILE}, unchanged since it was written",
                           f"{path} whose {kind} {name!r} does not match its digest")


def load_design(path: str | os.PathLike, *, rtol: float = 1e-6) -> FeedforwardDesign:
    """Load a design written by :meth:`FeedforwardDesign.save` and re-verify it (paper eq. 7).

    Every stored field is checked against its SHA-256 digest (any change is refused
    with the field named); then the closed loop ``F_l(P, Q)`` is rebuilt from the
    stored matrices, its stability checked and its H-infinity norm recomputed by
    :func:`spatial_hinf.hinf_norm`; it must equal the stored gamma.

    Parameters
    ----------
    path : path-like
    rtol : float
        Relative tolerance of the re-verification, in (0, 1).

    Returns
    -------
    FeedforwardDesign

    Raises
    ------
    InputError
        If the file is missing, not a design file, damaged, or changed since it was
        written (the message names the file and the field), or ``rtol`` is not in (0, 1).
    CertificateError
        If the stored controller fails re-verification.
    """
    rtol = check_positive("rtol", rtol)
    if rtol >= 1.0:
        raise fail("rtol", "a relative tolerance in (0, 1)", rtol)
    mats = read_npz(path, _DESIGN_FILE)
    if "header" not in mats:
        raise fail("path", _DESIGN_FILE, f"{path} with keys {sorted(mats)}")
    try:
        h = json.loads(str(mats.pop("header")))
    except ValueError as exc:
        raise fail("path", _DESIGN_FILE, f"{path} with an unreadable header ({exc})") from None
    if not isinstance(h, dict):
        raise fail("path", _DESIGN_FILE, f"{path} with a header of type {type(h).__name__}")
    _verify_digests(path, mats, h)
    try:
        Ts = float(h["Ts"])

        def sys(name: str) -> control.StateSpace:
            return make_ss(*(mats[f"{name}_{p}"] for p in "ABCD"), Ts)

        plant = GeneralizedPlant(sys("P"), int(h["nmeas"]), int(h["ncon"]))
        Q, M, K = sys("Q"), sys("M"), sys("K")
        pre = sys("prefilter") if "prefilter_A" in mats else None
        gamma = float(h["gamma"])
        fields = (h["kind"], float(h["dc_error"]), int(h["tau"]), bool(h["half_sample"]),
                  h["method"], h["status"], float(h["wall_time"]), h["settings"],
                  mats["input_map"])
    except (KeyError, TypeError, ValueError) as exc:
        raise fail("path", _DESIGN_FILE, f"{path} with a missing or malformed field "
                   f"({type(exc).__name__}: {exc})") from None
    kind, dc, tau, half, method, status, wall, settings, imap = fields
    cert = _certify(plant, Q, M, gamma, rtol)
    if abs(cert.norm - gamma) > rtol * gamma:
        raise CertificateError(f"{path}: stored gamma {gamma:.9g} but the stored "
                               f"controller achieves {cert.norm:.9g}")
    return FeedforwardDesign(kind, K, Q, M, pre, imap, float(cert.norm), cert, dc, plant, tau,
                             Ts, half, method, status, wall, settings)


def _loop_norm(plant: GeneralizedPlant, Q: control.StateSpace,
               cl: control.StateSpace) -> float:
    """``||F_l(P, Q)||_inf`` recomputed by :func:`hinf_norm` on a verified reduction.

    ``P12 Q`` cancels ``P11`` to ~1e-6 at low frequency (the tracking the design is
    for), so any evaluation of the full loop -- whose realisation holds Q's copy of
    the plant -- carries rounding noise of ~1e-11 ``||P11||`` amplified by the slow
    poles (measured: 4.3, 1.0 and 1.2 for the same point from three realisations).
    When the plant measures the reference itself (``C2 = 0``, ``D21 = I``,
    ``D22 = 0``) and Q is, to rounding, an exact copy of the plant driven by its own
    output (``A_Q = A + B2 C_Q``, ``B_Q = B1 + B2 D_Q`` -- both checked here on the
    matrices), the copy's error states are uncontrollable and
    ``F_l(P, Q) = (A_Q, B_Q, C1 + D12 C_Q, D11 + D12 D_Q)`` exactly; the norm is
    computed on that. Otherwise on the full loop.
    """
    S = plant.sys
    pt = partition(S, plant.nmeas, plant.ncon)
    structured = (np.all(pt.C2 == 0) and np.all(pt.D22 == 0)
                  and pt.D21.shape == (plant.n_w, plant.n_w)
                  and np.array_equal(pt.D21, np.eye(plant.n_w)))
    red = plant_copy_loop(pt, pt.A, pt.B1, *ss_data(Q)) if structured else None
    return hinf_norm(cl if red is None else make_ss(*red, S.dt))


def _p11_scale(plant: GeneralizedPlant, npts: int = 400) -> float:
    """Peak gain of ``P11`` on a frequency grid (the open-loop, ``u = 0`` norm).

    ``npts`` frequencies ``pi t^2``, ``t`` uniform in ``[0, 1]``, evaluated by one batched
    solve (``npts = 400``: 8-11 ms for the 33-state plant, 20 ms through python-control).
    """
    S = plant.sys
    nw, nz = plant.n_w, plant.n_z
    A, B, C, D = ss_data(S)
    z = np.exp(1j * np.pi * np.linspace(0.0, 1.0, npts) ** 2)
    if A.shape[0] == 0:
        return float(np.linalg.norm(D[:nz, :nw], 2))
    n = A.shape[0]
    res = np.linalg.solve(z[:, None, None] * np.eye(n) - A,
                          np.broadcast_to(B[:, :nw].astype(complex), (npts, n, nw)))
    g = C[:nz] @ res + D[:nz, :nw]
    return float(np.linalg.norm(g, 2, axis=(1, 2)).max())


def _certify(plant: GeneralizedPlant, Q: control.StateSpace, M: control.StateSpace,
             claimed: float, tol: float) -> Certificate:
    """Independent certificate: Q, M (hence K) and F_l(P, Q) stable, norm recomputed."""
    for name, s in (("Q", Q), ("M", M)):
        rho = _spectral_radius(np.asarray(s.A))
        if rho >= 1.0:
            raise CertificateError(f"{name} is unstable (spectral radius {rho:.9f}); "
                                   "the feedforward would diverge")
    cl = plant.lft(Q)
    rho = _spectral_radius(np.asarray(cl.A))
    stable = rho < 1.0
    norm = _loop_norm(plant, Q, cl) if stable else np.inf
    # a claim of 0 (exact inversion) is checked against rounding level: 1e-4 of the
    # open-loop gain ||P11||
    floor = 1e-4 * _p11_scale(plant) if claimed == 0.0 else 0.0
    cert = Certificate(rho, bool(stable), float(norm), float(max(claimed, floor)), float(tol),
                       None)
    if not cert.ok:
        raise CertificateError(f"closed loop failed verification: stable={stable}, "
                               f"recomputed norm {norm:.9g} > claimed {claimed:.9g}")
    return cert


_METHODS = ("lmi", "riccati", "fast")

#: Longest preview accepted, in samples. The preview plant holds ``tau`` delayed copies
#: of each reference channel, so the full-information solve grows with a power of the
#: state dimension between 2 and 3: the wafer-stage global design (method "fast") took
#: 0.8 s at tau = 5, 8 s at 100 and 26 s at 200 (one thread, shared 2-core machine), so
#: MAX_TAU costs tens of minutes; beyond it the dense matrices alone reach gigabytes.
MAX_TAU = 1000


def _check_model(model: Any) -> None:
    """The design model: a ModalModel whose flexible modes are damped.

    The coprime factors stabilise the rigid-body modes only (their state feedback acts
    on the rigid states), so an undamped flexible mode would stay on the unit circle.
    """
    if not isinstance(model, ModalModel):
        raise fail("model", "a ModalModel", type(model).__name__)
    nr = model.n_rigid
    if model.zeta is not None:
        bad = np.flatnonzero(model.zeta[nr:] <= 0) + nr
    else:
        nf = model.n_modes - nr
        A = np.block([[np.zeros((nf, nf)), np.eye(nf)],
                      [-np.diag(model.omega[nr:] ** 2), -model.D_m[nr:, nr:]]])
        ev = np.linalg.eigvals(A)
        bad = [] if np.all(ev.real < -1e-12 * np.abs(ev)) else ["(D_m)"]
    if len(bad):
        raise fail("model", "positive damping on every flexible mode (an undamped mode "
                   "cannot be stabilised by the rigid-body feedback of the coprime factors)",
                   f"undamped mode(s) {list(map(int, bad)) if model.zeta is not None else bad}")


def _check_ref_modes(ref_modes: Any, n: int) -> list[int]:
    """Reference modes: a non-empty sequence of distinct integer mode indices in [0, n)."""
    want = f"a non-empty tuple of distinct integer mode indices in [0, {n})"
    try:
        refs = list(ref_modes)
    except TypeError:
        raise fail("ref_modes", want, repr(ref_modes)) from None
    if (not refs or any(isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer))
                        for i in refs)
            or min(refs) < 0 or max(refs) >= n or len(set(refs)) != len(refs)):
        raise fail("ref_modes", want, repr(ref_modes))
    return [int(i) for i in refs]


def _design(kind: str, model: ModalModel, C_perf: np.ndarray, E_ref: np.ndarray,
            input_map: np.ndarray, *, tau: int, Ts: float, W_r0: Any, W_e: Any, method: str,
            F: np.ndarray | None, cancel_sampling_zeros: bool, settings: dict,
            paper_weights: bool = False, solver: str = "CLARABEL") -> FeedforwardDesign:
    _check_model(model)
    if not isinstance(tau, (int, np.integer)) or isinstance(tau, bool) or tau < 0:
        raise fail("tau", "a non-negative integer number of samples", repr(tau))
    if tau > MAX_TAU:
        raise fail("tau", f"a preview of at most MAX_TAU = {MAX_TAU} samples (the design "
                   "state grows by tau per reference channel, the solve about as its cube)",
                   int(tau))
    if method not in _METHODS:
        raise fail("method", "one of " + ", ".join(map(repr, _METHODS)), repr(method))
    Ts = check_positive("Ts", Ts)
    G = design_model(model, Ts, cancel_sampling_zeros=cancel_sampling_zeros)
    Wf, Wu, pre = _weights(W_r0, paper_weights, Ts)
    if isinstance(W_e, (control.StateSpace, control.TransferFunction)):
        We = _discrete_weight("W_e", control.ss(W_e), Ts, siso=False)
    else:
        We = as_array("W_e", W_e, shape=(None, C_perf.shape[0]))
    F = _rigid_feedback(model, G) if F is None else F
    N, M = coprime_factors(G, F)
    plant = tracking_plant(N, C_perf, E_ref, W_f=Wf, W_e=We, tau=int(tau), W_u=Wu)
    t0 = time.perf_counter()
    if method == "fast":
        fi = _FullInformation(plant)
        Qw, claimed, lower, iters = fi.solve()
        status = "converged" if fi.delay == 0 else "converged_regularised"
        settings = {**settings, "gamma_rejected": float(lower)}
        if fi.delay:
            settings["regularisation"] = float(fi.eps)
    else:
        res = hinfsyn(plant.sys, plant.nmeas, plant.ncon, method=method, solver=solver)
        Qw, claimed, iters, status = res.K, res.gamma, res.iterations, res.status
    wall = time.perf_counter() - t0
    cert = _certify(plant, Qw, M, claimed, 1e-3)
    n_w = input_map.shape[0]
    if pre is not None:
        pre = pre if n_w == 1 else control.append(*([pre] * n_w))
        pre = make_ss(*ss_data(pre), Ts)
    Qrun = Qw if pre is None else Qw * pre  # r0 -> v: the prefilter b^-1, then Q'
    # N Q stable = G_eta K stable (Bezout); dc tracking error of the unweighted loop
    dc = np.linalg.norm(E_ref - C_perf @ _dc_gain(N * Qrun), 2) / np.linalg.norm(E_ref, 2)
    aq, bq, cq, dq = ss_data(Qrun)
    K = M * make_ss(aq, bq @ input_map, cq, dq @ input_map, Ts)
    if dc > 1e-3:
        warnings.warn(f"{kind} design tracks with a {dc:.2e} relative DC error (> 1e-3): "
                      "raise the low-frequency gain of W_r0 (leave W_r0=None for the "
                      "boosted default, or use spatial_hinf.plant.reference_weight)",
                      RuntimeWarning, stacklevel=3)
    settings = {**settings, "tau": int(tau), "Ts": Ts, "method": method,
                "cancel_sampling_zeros": bool(cancel_sampling_zeros), "iterations": int(iters)}
    return FeedforwardDesign(kind, K, Qw, M, pre, np.asarray(input_map, dtype=float),
                             cert.norm, cert, float(dc), plant, int(tau), Ts,
                             bool(cancel_sampling_zeros), method, status, wall, settings)


def _paper_We(n: int) -> np.ndarray:
    return np.diag([PAPER_WE_HEAD] * min(4, n) + [1.0] * max(0, n - 4))


def design_global_feedforward(model: ModalModel, shapes: Any, domain: Any, *, tau: int = 5,
                              Ts: float = 1e-4, W_r0: Any = None, W_e: Any = None,
                              weight: Any = None, method: str = "fast",
                              paper_weights: bool = False, ref_modes: tuple[int, ...] = (0,),
                              quadrature: str = "trapezoid", n_quad: int | None = None,
                              F: np.ndarray | None = None, cancel_sampling_zeros: bool = True,
                              Lt: np.ndarray | None = None) -> FeedforwardDesign:
    """Global preview feedforward: minimise the weighted spatial norm of eq. (7).

    Builds ``Upsilon`` over ``domain`` (eq. 6), ``Lt`` (Lemma 1), the plant of
    eq. (9) with ``-W_e Lt G_eta`` in ``P12`` and solves it.

    Parameters
    ----------
    model : ModalModel
        Design model (e.g. identified, restricted to the control actuators).
    shapes : callable
        ``L(rho)``: points ``(N, 2)`` -> ``(N, n_m)`` (a :class:`ModeShapes`).
    domain : Disc, Rectangle or Polygon
        Region ``D`` of the spatial norm (the wafer).
    tau : int
        Preview in samples, any ``tau >= 0`` (paper: 5). Below the relative degree
        ``r`` of the control path (2 for the ZOH design model, paper Sec. 5.2) the
        discrete problem is singular (``D12 = 0``, :func:`spatial_hinf.plant.tracking_plant`):
        ``method="fast"`` then solves it regularised, ``[z; eps u]`` for a
        decreasing ``eps`` (kept in ``settings["regularisation"]``, status
        ``"converged_regularised"``), and certifies the best controller on the
        true plant -- gamma is an upper bound, measured within ~2e-5 of the
        optimum. gamma is non-increasing in ``tau``. At most :data:`MAX_TAU` (1000):
        the cost grows faster than ``tau^2`` (measured 8 s at ``tau = 100``, 26 s at 200).
    Ts : float
        Sample time (paper: 1e-4 s).
    W_r0 : control.StateSpace, optional
        SISO reference weight (default :func:`default_reference_weight`;
        ``paper_weights=True``: the 1 kHz low-pass ``f_1``).
    W_e : array_like or control.StateSpace, optional
        Output weight (default: paper's ``diag(20, 20, 20, 20, 1, ...)``).
    weight : callable, optional
        Spatial weighting ``lambda(rho)`` of the norm (paper: 1).
    method : {"fast", "lmi", "riccati"}
        Solver (all give the same optimum; see module docstring).
    paper_weights : bool
        Reproduce the literal paper weighting.
    ref_modes : tuple of int
        Modes with non-zero reference (paper: heave).
    quadrature, n_quad : str, int
        Quadrature of the Gram matrix (paper: trapezoid).
    F : array_like, optional
        Stabilising state feedback for the coprime factors.
    cancel_sampling_zeros : bool
        Cancel the ZOH sampling zeros (paper advice; on by default).
    Lt : array_like, optional
        Use this spatial factor instead of computing it.

    Returns
    -------
    FeedforwardDesign

    Raises
    ------
    InputError
        Bad options (tau < 0, weights, Ts above Nyquist, ...).
    SolverError, InfeasibleError, CertificateError
        From the synthesis.
    """
    from .spatial import spatial_factor, spatial_gram

    _check_model(model)
    n = model.n_modes
    refs = _check_ref_modes(ref_modes, n)
    if Lt is None:
        Ups = spatial_gram(shapes, domain, weight=weight, quadrature=quadrature, n=n_quad)
        if Ups.shape != (n, n):
            raise fail("shapes", f"{n} mode shapes, one per mode of the model",
                       f"{Ups.shape[0]} shapes")
        Lt = spatial_factor(Ups)
    Lt = as_array("Lt", Lt, shape=(n, n))
    W_e = _paper_We(n) if W_e is None else W_e
    settings = {"paper_weights": bool(paper_weights), "ref_modes": refs,
                "quadrature": quadrature}
    return _design("global", model, Lt, Lt[:, refs], np.eye(len(refs)), tau=tau, Ts=Ts,
                   W_r0=W_r0, W_e=W_e, method=method, F=F,
                   cancel_sampling_zeros=cancel_sampling_zeros, settings=settings,
                   paper_weights=paper_weights)


def design_local_feedforward(model: ModalModel, points: np.ndarray, *, shapes: Any = None,
                             tau: int = 5, Ts: float = 1e-4, W_r0: Any = None,
                             W_e: Any = None, method: str = "fast", paper_weights: bool = False,
                             ref_modes: tuple[int, ...] = (0,),
                             F: np.ndarray | None = None,
                             cancel_sampling_zeros: bool = True) -> FeedforwardDesign:
    """Local preview feedforward at the sensor points (paper Sec. 5.2, the baseline).

    ``L_bar = L(rho_bar)`` replaces ``Lt``, ``W_r = f_1 I_4``, ``W_e = I_4``: the
    local outputs track their references; the flexible modes are free.

    Parameters
    ----------
    model : ModalModel
        Design model.
    points : array_like, shape (n_p, 2)
        Local sensor coordinates ``rho_bar``.
    shapes : callable, optional
        ``L(rho)``; default: ``model.L_hat`` rows at matching ``model.sensor_xy``.
    tau, Ts, W_r0, W_e, method, paper_weights, ref_modes, F, cancel_sampling_zeros
        As in :func:`design_global_feedforward` (``W_e`` default ``I``).

    Returns
    -------
    FeedforwardDesign
        Its ``K`` takes the same reference ``r_0`` as the global design: the local
        references are ``L_bar[:, ref_modes] r_0``.

    Raises
    ------
    InputError
        If the points do not match sensors of the model (without ``shapes``).
    """
    _check_model(model)
    refs = _check_ref_modes(ref_modes, model.n_modes)
    pts = as_points("points", points)
    if shapes is None:
        if model.sensor_xy is None:
            raise fail("shapes", "mode shapes (the model has no sensor_xy to look up)", None)
        d = np.linalg.norm(model.sensor_xy[None, :, :] - pts[:, None, :], axis=2)
        idx = d.argmin(axis=1)
        if np.any(d[np.arange(len(pts)), idx] > 1e-9):
            raise fail("points", "coordinates of the model's sensors (or pass shapes=)",
                       pts.tolist())
        Lbar = model.L_hat[idx]
    else:
        Lbar = as_array("shapes(points)", shapes(pts), ndim=2)
        if Lbar.shape != (len(pts), model.n_modes):
            raise fail("shapes", f"{model.n_modes} mode shapes at {len(pts)} points, one per "
                       "mode of the model", f"shape {Lbar.shape}")
    W_e = np.eye(len(pts)) if W_e is None else W_e
    settings = {"paper_weights": bool(paper_weights), "ref_modes": refs,
                "points": pts.tolist()}
    return _design("local", model, Lbar, np.eye(len(pts)), Lbar[:, refs], tau=tau, Ts=Ts,
                   W_r0=W_r0, W_e=W_e, method=method, F=F,
                   cancel_sampling_zeros=cancel_sampling_zeros, settings=settings,
                   paper_weights=paper_weights)


