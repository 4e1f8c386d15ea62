"""Preview full-information H-infinity at linear cost in the preview length.

The preview plant (paper eq. 9, commuted, advanced to ``D12`` of full rank) is a *small*
disturbance-feedforward plant ``S`` (``x+ = A x + G d + B u``, ``z = C x + Dd d + D u``,
``y = w``) whose disturbance is the reference delayed by ``L`` samples, ``d(t) = w(t - L)``:
the augmented state is ``[x; s_1 .. s_L]`` with the shift register ``s_1+ = w``,
``s_(j+1)+ = s_j``, ``d = s_L`` (:meth:`PreviewFullInformation.augmented`). Its
full-information Riccati equation has ``n + L m`` states; solved densely it costs about
``(n + L m)^3`` per level. Its stabilising solution has a closed form in ``L`` small
steps (derivation below), ``O(L n^3)`` per level, and so do the central controller and
the bounded-real certificate of its closed loop.

Derivation (saddle-point trajectories; Hazell & Limebeer 2008 take the same route).
The stabilising solution ``X`` maps every initial state to the costate of the saddle
trajectory, ``X x(0) = xi(0)``, and along that trajectory ``xi(t) = A'xi(t+1) + C'z(t)``
and the stationarity conditions in ``u`` and ``w`` hold. Unrolling the shift register's
costates, the worst ``w(t)`` is stationary with respect to ``d(t + L)`` at time ``t + L``:
from ``t = L`` on, the plant follows the Hamiltonian dynamics of the small game *without*
preview (``u`` and ``d`` both chosen), and a decaying trajectory lies in that game's
stable subspace, ``lambda(t) = X_s x(t)`` with ``X_s`` the stabilising solution of the
small problem's Riccati equation (which need not be semidefinite). Before ``t = L`` the
disturbances ``d(0..L-1) = s_L(0) .. s_1(0)`` are known: an ``L``-step LQ tracking problem
with terminal cost ``X_s``, solved by the backward recursion ``P_L = X_s``,
``P_t = Ric_u(P_(t+1))`` with affine costates ``zeta_t``. Hence

* ``X_11 = P_0`` and ``X_12 = [Y_1 .. Y_L]``, ``Y_(L-t) = Acl_0' .. Acl_(t-1)' g_t``;
* the ``w`` Schur complement is ``-g^2 + W_11 - Y_1' B Huu^-1 B' Y_1`` with ``W_11`` the cost
  of the newest reference sample, a sum over the ``L`` preview steps;
* ``X_22 = W`` solves the Stein equation ``W = Z'WZ + K`` of the nilpotent shift ``Z``
  (``K`` sparse plus rank ``m + n_u``, its first row from one forward trajectory), so it
  is a sum along block diagonals.

No preview beats the pointwise bound ``sup_w min_V ||P11 + P12 V||`` (:meth:`limit`),
and a long preview meets it when the performance is limited by output directions the
controls cannot reach. The search starts from that bound: its first level lies just
above it, and when that level is achieved the search has converged in one level.

References
----------
R. Hazell and D. J. N. Limebeer, "An efficient algorithm for discrete-time H-infinity
preview control", Automatica 44 (2008) 2441-2448.
M. Green and D. J. N. Limebeer, *Linear Robust Control*, Prentice Hall 1995, ch. 11.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from ..errors import SolverError
from ..lti import balance_scaling, make_ss, p11_peak, spectral_bound, ss_data
from .full_information import open_loop_cost_scale, pointwise_bound, polished_max, x_psd
from .norms import hinf_norm
from .riccati import dare
from .search import LevelOutcome, verified_search

__all__ = ["PreviewFullInformation", "PreviewLevel", "BRACKET_RTOL"]

#: A search whose largest rejected level lies further below its certified norm than this
#: (relative) has not closed its bracket (:attr:`PreviewFullInformation.bracket_closed`).
BRACKET_RTOL = 1e-6


@dataclass(frozen=True)
class PreviewLevel:
    """The structured stabilising solution at one level (balanced, whitened units).

    ``P0`` is ``X_11`` (``n x n``), ``Y`` is ``X_12`` (``n x L m``, block ``j`` couples the
    plant to ``s_j``), ``schur`` the ``w`` Schur complement (must be negative definite),
    ``Kx`` (``n_u x (n + L m)``) and ``Kw`` the central gains, ``Xs`` the small Riccati
    solution; ``P``, ``Acl``, ``gv``, ``KJ``, ``H`` the recursion per step and ``zeta`` the
    costates of the newest sample (kept for :meth:`PreviewFullInformation.x_full`).
    """

    g: float
    Xs: np.ndarray
    P0: np.ndarray
    Y: np.ndarray
    Huu: np.ndarray
    schur: np.ndarray
    Kx: np.ndarray
    Kw: np.ndarray
    P: np.ndarray
    Acl: np.ndarray
    gv: np.ndarray
    KJ: np.ndarray
    H: np.ndarray
    zeta: np.ndarray
    W11: np.ndarray


class PreviewFullInformation:
    """Full-information H-infinity preview design from the small plant and the preview.

    Parameters
    ----------
    S : control.StateSpace
        The small disturbance-feedforward plant (no shift register): inputs ``[d; u]``,
        outputs ``[z; y]`` with ``y = d``; ``D12`` of full column rank (a regular path).
    nmeas, ncon : int
        Sizes of ``y`` (= ``m``, the reference channels) and ``u``.
    L : int
        Length of the shift register (>= 1): ``d(t) = w(t - L)``.

    Raises
    ------
    SolverError
        If ``D12`` is not of full column rank or ``L < 1``.
    """

    def __init__(self, S: control.StateSpace, nmeas: int, ncon: int, L: int) -> None:
        if int(L) < 1:
            raise SolverError(f"preview: the shift register needs L >= 1 samples, got {L}")
        self.S, self.L, self.Ts = S, int(L), float(S.dt)
        a, b, c, d = ss_data(S)
        m, nu = b.shape[1] - ncon, ncon
        nz = c.shape[0] - nmeas
        self.m, self.nu, self.nz, self.n = m, nu, nz, a.shape[0]
        _, sv, vt = np.linalg.svd(d[:nz, m:], full_matrices=False)
        if sv.size < nu or sv[-1] <= 1e-9 * max(sv[0], 1e-300):
            raise SolverError("preview: D12 is not of full column rank (preview shorter "
                              "than the relative degree); use the augmented route")
        self.Tu = vt.T / sv  # whitened controls: D Tu has orthonormal columns
        self.sc = sc = balance_scaling(a, b[:, :m + nu], c[:nz])
        self.A = a * sc[None, :] / sc[:, None]
        self.G, self.B = b[:, :m] / sc[:, None], (b[:, m:] @ self.Tu) / sc[:, None]
        self.C, self.Dd, self.D = c[:nz] * sc[None, :], d[:nz, :m], d[:nz, m:] @ self.Tu
        # semidefiniteness of X11 is judged as FullInformation judges X: against the
        # open-loop cost of the plant states (the register does not change it)
        Cd = np.hstack([self.C, self.Dd])
        self.x_scale = 1e-6 * np.linalg.norm(Cd.T @ Cd, 2) / max(
            1.0 - spectral_bound(self.A, True), 1e-12)
        self.cost_scale = open_loop_cost_scale(self.A, self.C.T @ self.C)
        self.why: list[str] = []
        self.bracket_closed = False
        self._limit: float | None = None

    # ------------------------------------------------------------------ the recursion
    def level(self, g: float, psd: bool = True) -> PreviewLevel | None:
        """The structured FI Riccati test at level ``g``: the solution, or ``None``.

        Rejects (reason in :attr:`why`) when the small Riccati equation has no
        stabilising solution, ``X_11 = P0`` is not semidefinite, a step of the
        recursion is singular, the ``w`` Schur complement is not negative definite, the
        central controller's loop is unstable, or (``psd``) ``X`` is not semidefinite
        (:meth:`_indefinite`).
        """
        A, G, B, C, Dd, D = self.A, self.G, self.B, self.C, self.Dd, self.D
        m = self.m
        Bb, Db = np.hstack([G, B]), np.hstack([Dd, D])
        R = Db.T @ Db - np.diag(np.r_[np.full(m, g * g), np.zeros(self.nu)])
        try:
            Xs = dare(A, Bb, C.T @ C, R, C.T @ Db)
        except (np.linalg.LinAlgError, ValueError) as exc:
            self.why.append(f"small are: {exc}")
            return None
        try:
            P, Acl, gv, KJ, Hs, zeta, Wsum = self._backward(Xs)
        except np.linalg.LinAlgError as exc:
            self.why.append(f"preview recursion: {exc}")
            return None
        P0 = P[0]
        ok, ev_min = x_psd(P0, self.x_scale, self.cost_scale)
        if not ok:
            self.why.append(f"X11 not psd ({ev_min:.3g})")
            return None
        Y = self._coupling(Acl, gv)
        Huu = np.eye(self.nu) + B.T @ P0 @ B
        BY1 = B.T @ Y[:, :m]
        schur = -g * g * np.eye(m) + Wsum - BY1.T @ np.linalg.solve(Huu, BY1)
        if np.linalg.eigvalsh(schur).max() >= 0:
            self.why.append("H_ww Schur complement not negative definite")
            return None
        Kx, Kw = self._gains(P0, Y, Huu)
        # the controller's copy is block triangular over the nilpotent register: its
        # spectrum is that of A + B Kp and zeros, so this is the stabilising condition
        if spectral_bound(A + B @ Kx[:, :self.n], True) >= 1.0:
            self.why.append("closed loop unstable")
            return None
        lv = PreviewLevel(g, Xs, P0, Y, Huu, schur, Kx, Kw, P, Acl, gv, KJ, Hs, zeta, Wsum)
        bad = self._indefinite(lv) if psd else ""
        if bad:
            self.why.append(bad)
            return None
        return lv

    def _backward(self, Xs: np.ndarray) -> tuple[np.ndarray, ...]:
        """``P_t`` (``t = 0..L``), ``Acl_t``, ``g_t``, ``[K_t J_t]``, ``H_t`` and ``W_11``.

        ``P_(L) = X_s``; at each step the controls minimise with the disturbance known:
        ``H = I + B'PB``, ``K = H^-1 (B'PA + D'C)``, ``J = H^-1 (B'PG + D'Dd)``,
        ``Acl = A - B K``, ``g = A'PG + C'Dd - (B'PA + D'C)' J`` and
        ``P <- A'PA + C'C - (B'PA + D'C)' K``. ``W_11`` is the cost of a unit newest sample
        ``s_1`` (it reaches the plant at ``t = L - 1``): its own term there, less what
        the controls recover by acting on its costate ``zeta`` during the ``L - 1``
        earlier steps (``zeta_t = Acl_t' zeta_(t+1)``, gain ``zeta' B H^-1 B' zeta``).
        """
        A, G, B, L = self.A, self.G, self.B, self.L
        n, m = self.n, self.m
        P = np.empty((L + 1, n, n))
        Acl, gv = np.empty((L, n, n)), np.empty((L, n, m))
        Hs, KJs = np.empty((L, self.nu, self.nu)), np.empty((L, self.nu, n + m))
        P[L] = Xs
        # one product per step serves the plant, disturbance and control columns
        AGB = np.hstack([A, G, B])
        CCd = self.C.T @ np.hstack([self.C, self.Dd])
        DCd = self.D.T @ np.hstack([self.C, self.Dd])
        eye = np.eye(self.nu)
        for t in range(L - 1, -1, -1):
            PM = P[t + 1] @ AGB
            BPM = B.T @ PM
            Hs[t] = H = eye + BPM[:, n + m:]
            NN = BPM[:, :n + m] + DCd  # [B'PA + D'C, B'PG + D'Dd]
            KJs[t] = KJ = np.linalg.solve(H, NN)
            Pg = A.T @ PM[:, :n + m] + CCd - NN[:, :n].T @ KJ  # [P_t, g_t]
            P[t] = 0.5 * (Pg[:, :n] + Pg[:, :n].T)
            gv[t] = Pg[:, n:]
            if t == L - 1:
                W11 = self.Dd.T @ self.Dd + G.T @ Xs @ G - NN[:, n:].T @ KJ[:, n:]
        Acl = A[None] - B[None] @ KJs[:, :, :n]
        # zeta of the newest sample, backward from t = L - 1; its recovered cost, batched
        zeta = np.empty((L, n, m))
        zeta[L - 1] = gv[L - 1]
        for t in range(L - 2, -1, -1):
            zeta[t] = Acl[t].T @ zeta[t + 1]
        if L > 1:
            Bz = B.T[None] @ zeta[1:]
            W11 = W11 - np.sum(Bz.transpose(0, 2, 1) @ np.linalg.solve(Hs[:L - 1], Bz), axis=0)
        return P, Acl, gv, KJs, Hs, zeta, 0.5 * (W11 + W11.T)

    def _indefinite(self, lv: PreviewLevel) -> str:
        """Why ``X`` is not positive semidefinite, or ``""``: its test in ``L`` steps.

        ``x'Xx`` is the cost of the saddle trajectory: ``L`` steps with the register's
        samples as known disturbances and the controls stationary, then
        ``x(L)' X_s x(L)``. When every step's ``H_t = I + B'P_(t+1)B`` is positive
        definite the controls *minimise* that cost, so ``X >= 0`` iff the cost is
        nonnegative for all initial states, samples and controls: an LQ problem with the
        inputs ``[u; d]`` and terminal cost ``X_s``, nonnegative iff every step's input
        Hessian ``R_t = [D Dd]'[D Dd] + [B G]' Pi [B G]`` is semidefinite and the
        resulting ``Pi_0`` is (``Pi_L = X_s``; ``R_t`` judged against its own scale,
        ``Pi_0`` as ``X11`` is). Otherwise (an indefinite ``X_s`` can make some ``H_t``
        indefinite: the stationary controls are then not a minimum) the whole ``X`` is
        formed (:meth:`x_full`) and its eigenvalues are judged.
        """
        if np.linalg.eigvalsh(lv.H)[:, 0].min() <= 0.0:
            X = self.x_full(lv)
            scale = np.r_[self.cost_scale, np.ones(self.L * self.m)] if (
                self.cost_scale is not None) else None
            ok, ev_min = x_psd(X, self.x_scale, scale)
            return "" if ok else f"X not psd ({ev_min:.3g})"
        A = self.A
        BG, DD = np.hstack([self.B, self.G]), np.hstack([self.D, self.Dd])
        RD, SD, CC = DD.T @ DD, self.C.T @ DD, self.C.T @ self.C
        Pi = lv.Xs
        for t in range(self.L - 1, -1, -1):
            PB = Pi @ BG
            R = RD + BG.T @ PB
            S = A.T @ PB + SD
            try:  # positive definite (a Cholesky factor exists): the usual case
                np.linalg.cholesky(R)
                SRS = S @ np.linalg.solve(R, S.T)
            except np.linalg.LinAlgError:
                ev = np.linalg.eigvalsh(R)
                if ev[0] < -1e-9 * max(abs(ev[-1]), 1e-300):
                    return f"X not psd (preview step {t}: input Hessian {ev[0]:.3g})"
                SRS = S @ np.linalg.lstsq(R, S.T, rcond=1e-12)[0]
            Pi = A.T @ (Pi @ A) + CC - SRS
            Pi = 0.5 * (Pi + Pi.T)
        ok, ev_min = x_psd(Pi, self.x_scale, self.cost_scale)
        return "" if ok else f"X not psd (preview: {ev_min:.3g})"

    def _coupling(self, Acl: np.ndarray, gv: np.ndarray) -> np.ndarray:
        """``X_12 = [Y_1 .. Y_L]``: ``Y_(L-t) = Acl_0' .. Acl_(t-1)' g_t`` (the costate at
        ``t = 0`` of a unit sample reaching the plant at ``t``)."""
        L, m, n = self.L, self.m, self.n
        Psi = np.empty((L, n, n))  # Psi_t = Acl_0' .. Acl_(t-1)'
        Psi[0] = np.eye(n)
        for t in range(L - 1):
            Psi[t + 1] = Psi[t] @ Acl[t].T
        Yt = Psi @ gv  # Y_(L-t), t = 0..L-1
        return Yt[::-1].transpose(1, 0, 2).reshape(n, L * m)

    def _gains(self, P0: np.ndarray, Y: np.ndarray, Huu: np.ndarray) -> tuple[np.ndarray, ...]:
        """Central gains ``u = Kx [x; s] + Kw w`` of the augmented problem:
        ``Kx = -Huu^-1 (B2'XA + D12'C)``, ``Kw = -Huu^-1 B2'X B1`` with the structure of
        ``A`` (the shift moves ``Y_(j+1)`` onto ``s_j``; ``s_L`` feeds the plant)."""
        m, B = self.m, self.B
        rhs = np.hstack([B.T @ P0 @ self.A + self.D.T @ self.C, B.T @ Y[:, m:],
                         B.T @ P0 @ self.G + self.D.T @ self.Dd, B.T @ Y[:, :m]])
        K = -np.linalg.solve(Huu, rhs)
        return K[:, :-m], K[:, -m:]

    # ------------------------------------------------------------- augmented matrices
    def _aug(self) -> tuple[np.ndarray, ...]:
        """Augmented ``(A, B1, B2, C1, D11, D12)`` in balanced, whitened units (dense)."""
        n, m, L = self.n, self.m, self.L
        N = n + L * m
        A = np.zeros((N, N))
        A[:n, :n], A[:n, N - m:] = self.A, self.G
        A[n + m:, n:N - m] = np.eye((L - 1) * m)
        B1 = np.zeros((N, m))
        B1[n:n + m] = np.eye(m)
        B2 = np.vstack([self.B, np.zeros((L * m, self.nu))])
        C = np.hstack([self.C, np.zeros((self.nz, (L - 1) * m)), self.Dd])
        return A, B1, B2, C, np.zeros((self.nz, m)), self.D

    # ------------------------------------------------------------ the full solution
    def x_full(self, lv: PreviewLevel) -> np.ndarray:
        """The whole stabilising solution ``X = [[P0, Y], [Y', W]]`` (balanced units).

        ``W`` solves the ``(2, 2)`` block of the augmented Riccati equation, the Stein
        equation ``W = Z'WZ + K`` of the shift ``Z`` (``(Z'WZ)_ij = W_(i+1, j+1)``), so
        ``W_ij = K_ij + W_(i+1, j+1)``: a sum along block diagonals from ``W_(L+1, .) = 0``.
        ``K`` holds ``X``'s other blocks and the first block row of ``W``
        (:meth:`_w_first`) through the rank-``m + n_u`` gain term.
        """
        L, m, n = self.L, self.m, self.n
        P0, Y = lv.P0, lv.Y
        w1 = self._w_first(lv)  # (L m) x m: W_(j, 1)
        Rw = np.zeros((m, L * m))
        Rw[:, :-m] = w1[m:].T  # W_(1, j+1)
        Rw[:, -m:] += Y[:, :m].T @ self.G
        Ru = -lv.Huu @ lv.Kx[:, n:]
        Rs = np.vstack([Rw, Ru])
        By1 = self.B.T @ Y[:, :m]
        Rt = np.block([[lv.W11 - lv.g ** 2 * np.eye(m), By1.T], [By1, lv.Huu]])
        K = -Rs.T @ np.linalg.solve(Rt, Rs)
        GY = self.G.T @ Y[:, m:]  # row L: G' Y_(j+1), j < L
        K[-m:, :-m] += GY
        K[:-m, -m:] += GY.T
        K[-m:, -m:] += self.G.T @ P0 @ self.G + self.Dd.T @ self.Dd
        W = np.zeros(((L + 1) * m, (L + 1) * m))
        for i in range(L - 1, -1, -1):
            r = slice(i * m, (i + 1) * m)
            W[r, :L * m] = K[r] + W[(i + 1) * m:(i + 2) * m, m:]
        W = W[:L * m, :L * m]
        W = 0.5 * (W + W.T)
        return np.block([[P0, Y], [Y.T, W]])

    def _w_first(self, lv: PreviewLevel) -> np.ndarray:
        """``W_(j, 1)``, ``j = 1..L``: chain costates of a unit newest sample ``s_1``.

        The sample reaches the plant at ``t = L - 1``; the controls anticipate it through
        its costate ``zeta_(t+1)`` (``zeta_(L-1) = g_(L-1)``, ``zeta_t = Acl_t' zeta_(t+1)``,
        ``zeta_L = 0``). Simulating ``x(0) = 0`` forward, the costate of ``s_j`` is that of
        the disturbance it becomes at ``t = L - j``: ``G' lambda(t+1) + Dd' z(t)``, with
        ``lambda(t+1) = P_(t+1) x(t+1) + zeta_(t+1)``.
        """
        A, G, B, C, Dd, D, L = self.A, self.G, self.B, self.C, self.Dd, self.D, self.L
        n, m = self.n, self.m
        zeta = np.concatenate([lv.zeta, np.zeros((1, n, m))])  # zeta_L = 0
        x = np.zeros((n, m))
        out = np.empty((L * m, m))
        for t in range(L):
            dt = np.eye(m) if t == L - 1 else np.zeros((m, m))
            K, J = lv.KJ[t][:, :n], lv.KJ[t][:, n:]
            u = -K @ x - J @ dt - np.linalg.solve(lv.H[t], B.T @ zeta[t + 1])
            z = C @ x + Dd @ dt + D @ u
            x = A @ x + G @ dt + B @ u
            lam = lv.P[t + 1] @ x + zeta[t + 1]
            j = L - t
            out[(j - 1) * m:j * m] = G.T @ lam + Dd.T @ z
        return out

    # ------------------------------------------------------------ plant and controller
    def augmented(self) -> control.StateSpace:
        """The preview plant ``[x; s_1 .. s_L]`` in the small plant's own coordinates.

        ``d = s_L`` drives the small plant, ``s_1+ = w``; outputs ``[z; y = w]``. Its
        transfer function is the small plant's with ``z^-L`` on ``d``, i.e. that of
        :func:`spatial_hinf.plant.tracking_plant` at ``tau = r + L`` (the delay and the
        SISO weight commute).
        """
        a, b, c, d = ss_data(self.S)
        n, m, nu, nz, L = self.n, self.m, self.nu, self.nz, self.L
        N = n + L * m
        A = np.zeros((N, N))
        A[:n, :n], A[:n, N - m:] = a, b[:, :m]
        A[n + m:, n:N - m] = np.eye((L - 1) * m)
        B = np.zeros((N, m + nu))
        B[:n, m:], B[n:n + m, :m] = b[:, m:], np.eye(m)
        C = np.zeros((nz + m, N))
        C[:nz, :n], C[:nz, N - m:] = c[:nz], d[:nz, :m]
        D = np.zeros((nz + m, m + nu))
        D[:nz, m:], D[nz:, :m] = d[:nz, m:], np.eye(m)
        return make_ss(A, B, C, D, self.Ts)

    def _scale(self) -> np.ndarray:
        """State scaling of the augmented plant: the small plant's, 1 on the register."""
        return np.r_[self.sc, np.ones(self.L * self.m)]

    def controller(self, lv: PreviewLevel) -> control.StateSpace:
        """The central controller ``u = Kx x^ + Kw w`` on an exact copy of :meth:`augmented`
        (the same state-space as the augmented solve's), in the plant's coordinates."""
        A, B1, B2, _, _, _ = self._aug()
        f = self._scale()
        a = (A + B2 @ lv.Kx) * f[:, None] / f[None, :]
        b = (B1 + B2 @ lv.Kw) * f[:, None]
        return make_ss(a, b, (self.Tu @ lv.Kx) / f[None, :], self.Tu @ lv.Kw, self.Ts)

    # ------------------------------------------------------- closed loop, frequency domain
    def _loop_parts(self, lv: PreviewLevel) -> tuple[np.ndarray, ...]:
        """The closed loop ``w -> z`` as a small system fed by an FIR filter.

        With ``u = Kp x + sum_j Ks_j s_j + Kw w`` the plant is the ``n``-state
        ``(Ac, Cc) = (A + B Kp, C + D Kp)`` driven through ``[B; D]`` by
        ``V(z) = Kw + sum_j Ks_j z^-j`` and through ``[G; Dd]`` by ``z^-L``: exactly
        ``T(z) = Cc (zI - Ac)^-1 (B V + G z^-L) + D V + Dd z^-L``. ``Ac`` also comes in
        complex Schur form ``U T U*``, whose triangular resolvent is cheap for many ``z``
        and well defined where repeated poles (identical channels) make an eigenvector
        basis defective.
        """
        n, m, L = self.n, self.m, self.L
        Kp = lv.Kx[:, :n]
        Ks = lv.Kx[:, n:].reshape(self.nu, L, m)
        Ac, Cc = self.A + self.B @ Kp, self.C + self.D @ Kp
        T, U = sla.schur(Ac, output="complex")
        return Ac, Cc, T, U, Ks, lv.Kw

    def _fir(self, parts: tuple[np.ndarray, ...], w: np.ndarray) -> np.ndarray:
        """``V(e^{j w}) = Kw + sum_j Ks_j e^{-j w j}`` at the frequencies ``w``, shape
        ``(len(w), n_u, m)``: by one FFT on the uniform grid ``w_k = pi k / K``
        (``O(K log K)``, ``K >= L``), by the sum elsewhere."""
        Ks, Kw = parts[4], parts[5]
        K = w.size - 1
        if K >= self.L and np.array_equal(w, np.linspace(0.0, np.pi, K + 1)):
            x = np.zeros((2 * K, *Ks.shape[::2]), dtype=complex)
            x[1:self.L + 1] = Ks.transpose(1, 0, 2)
            return Kw[None] + np.fft.fft(x, axis=0)[:K + 1]
        E = np.exp(-1j * np.outer(np.arange(1, self.L + 1), w))  # z^-j, j = 1..L
        return Kw[None] + np.einsum("ujm,jk->kum", Ks, E)

    def _response(self, parts: tuple[np.ndarray, ...], w: np.ndarray,
                  exact: bool = False) -> np.ndarray:
        """``sigma_max T(e^{j w})`` at the frequencies ``w`` (rad/sample), vectorised.

        ``exact=False``: the resolvent by back substitution in the Schur basis, to locate
        peaks (the unitary basis mixes the balanced states' scales: its values carry a
        relative error near ``1e-8``); ``exact=True``: LU solves of ``zI - Ac`` itself,
        accurate to rounding, for the values kept.
        """
        Ac, Cc, T, U = parts[:4]
        z = np.exp(1j * w)
        V = self._fir(parts, w)
        zl = (z ** -self.L)[:, None, None]
        F = self.B @ V + self.G[None] * zl
        if exact:
            x = Cc @ np.linalg.solve(z[:, None, None] * np.eye(self.n) - Ac, F)
        else:
            b = U.conj().T @ F
            x = np.empty_like(b)
            for i in range(self.n - 1, -1, -1):  # (zI - T) x = b, T upper triangular
                x[:, i] = (b[:, i] + np.einsum("j,kjm->km", T[i, i + 1:], x[:, i + 1:])) / (
                    z - T[i, i])[:, None]
            x = (Cc @ U) @ x
        g = x + self.D @ V + self.Dd[None] * zl
        if self.m == 1:
            return np.sqrt(np.sum(np.abs(g[:, :, 0]) ** 2, axis=1))
        return np.linalg.norm(g, 2, axis=(1, 2))

    def response_peak(self, lv: PreviewLevel) -> float:
        """The largest ``sigma_max`` of the closed loop found on a frequency grid, the best
        points polished: an attained value, hence a *lower* bound on its norm.

        The grid is uniform with ``8 L`` points (at least 512; the register's ripple has
        period ``2 pi / L``) and logarithmic below it (the slow weight poles near
        ``z = 1``); :func:`~spatial_hinf.synthesis.full_information.polished_max`
        zooms in on the three largest points. A smooth peak is then found to rounding.
        """
        parts = self._loop_parts(lv)
        return polished_max(lambda w, exact=False: self._response(parts, w, exact),
                             max(512, 8 * self.L))

    def limit(self) -> float:
        """The pointwise bound ``sup_w min_V ||P11 + P12 V||`` of the small plant
        (:func:`~spatial_hinf.synthesis.full_information.pointwise_bound`, computed once):
        no controller does better, whatever its preview, since ``|z^-L| = 1`` on the unit
        circle. It is the limit of an infinitely long preview.
        """
        if self._limit is not None:
            return self._limit
        self._limit = pointwise_bound(self.A, self.G, self.B, self.C, self.Dd, self.D)
        return self._limit

    # ------------------------------------------------------------------ the search
    def solve(self, gamma_tol: float = 1e-9, max_steps: int = 80,
              certify: Callable[[control.StateSpace], float] | None = None
              ) -> tuple[control.StateSpace, float, float, int]:
        """The best controller of the gamma search on the structured Riccati test.

        Each level's central controller is judged by :meth:`response_peak`, a value its
        closed loop attains (so a level whose peak exceeds it is certainly not achieved),
        at ``O(L)`` cost instead of the ``O((n + L m)^3)`` of an exact norm per level.
        The controller the search ends with is then certified by ``certify`` (the exact
        norm of its closed loop, :func:`~spatial_hinf.synthesis.norms.hinf_norm` by
        default); should the two disagree (a peak the grid missed), the search is
        repeated with every level certified exactly.

        :attr:`bracket_closed` tells whether the lower bound lies within
        :data:`BRACKET_RTOL` below the result and no rejected level lies above it; if
        not, the levels between were accepted by the recursion but not achieved by
        their controllers, or a level was rejected that a controller achieves: a sign
        of rounding (the caller then solves the augmented plant densely).

        Returns
        -------
        Q : control.StateSpace
            Controller on the plant :meth:`augmented`.
        achieved : float
            Its certified norm.
        lower : float
            The lower bound: the largest of :meth:`limit` and the levels the Riccati
            test rejected below ``achieved``.
        steps : int
            Levels evaluated.
        """
        exact = certify or self._exact_norm
        floor = self.limit()
        res = self._search(gamma_tol, max_steps, lambda lv, Q: self.response_peak(lv), floor)
        nrm = exact(res.controller)
        steps, rejected = res.levels, res.rejected
        # the peak is attained, so below the exact norm; the exact one (an upper bound
        # within 2 rtol of the peak it finds) must agree with it to the search's tolerance
        if not abs(nrm - res.norm) <= 10.0 * gamma_tol * res.norm:
            self.why.append(f"grid peak {res.norm:.10g} but exact norm {nrm:.10g}")
            res = self._search(gamma_tol, max_steps, lambda lv, Q: exact(Q), floor)
            nrm, steps, rejected = res.norm, steps + res.levels, rejected + res.rejected
        # the bound holds whatever the search found (a grid peak may round below it)
        lo = max(res.lower if res.lower is not None else 0.0, floor)
        # rejections close the bracket from below in a sound search; levels accepted but
        # not achieved all the way down mean the recursion lost the solution to rounding
        # (near-exact tracking: X ~ eps times the open-loop cost), not that they are low.
        # Feasibility is monotone in the level, so a rejection above a certified norm
        # (beyond the resolution the bracket is judged at) proves the test wrong on this
        # plant: then no rejection is a bound.
        self.bracket_closed = bool(lo >= nrm * (1.0 - BRACKET_RTOL) and not any(
            g > nrm * (1.0 + BRACKET_RTOL) for g in rejected))
        return res.controller, float(nrm), float(lo), steps

    def _search(self, gamma_tol: float, max_steps: int,
                judge: Callable[[PreviewLevel, control.StateSpace], float],
                floor: float) -> Any:
        """:func:`~spatial_hinf.synthesis.search.verified_search` on :meth:`level`
        from the lower bound ``floor`` (:meth:`limit`); ``judge(level, Q)`` gives the
        value a level's controller is held to."""

        def evaluate(g: float) -> LevelOutcome:
            lv = self.level(g, psd=False)
            if lv is not None:
                Q = self.controller(lv)
                value = judge(lv, Q)
                # a level its controller achieves is feasible, so X >= 0 there: the test
                # of X (as costly as the recursion) only decides whether a level that is
                # not achieved is a rejection, i.e. a lower bound
                bad = "" if value <= g else self._indefinite(lv)
                if not bad:
                    return LevelOutcome(Q, value, False)
                self.why.append(bad)
            # every rejection is a lower bound; the small equation's too: from t = L on
            # the saddle trajectories of a feasible level decay in its stable subspace
            return LevelOutcome(None, np.inf, True, self.why[-1] if self.why else "")

        # u = 0 achieves ||P11||, the small plant's (|z^-L| = 1 on the unit circle)
        g0 = 2.0 * p11_peak(self.S, self.m, self.nz, 64) + 1e-300
        # the first level just above the bound: the optimum when the preview is long
        # enough to meet the bound, and then achieved by its central controller
        res = verified_search(evaluate, g0, tol=gamma_tol, max_levels=max_steps,
                              floor=floor, first=floor * (1.0 + gamma_tol) if floor else None)
        if res is None:
            raise SolverError("preview: no gamma level passed the structured full-information "
                              f"Riccati test (last: {self.why[-1] if self.why else '?'})")
        return res

    def _exact_norm(self, Q: control.StateSpace) -> float:
        """Exact norm of ``Q``'s plant-copy loop on :meth:`augmented` (``P22 = 0``, ``y = w``)."""
        a, b, c, d = ss_data(Q)
        P = self.augmented()
        nz, m = self.nz, self.m
        cl = make_ss(a, b, P.C[:nz] + P.D[:nz, m:] @ c, P.D[:nz, :m] + P.D[:nz, m:] @ d,
                     self.Ts)
        return hinf_norm(cl) if spectral_bound(a[:self.n, :self.n], True) < 1.0 else np.inf

