"""Step I1: structured least-squares modal fit of a MIMO FRF (paper Sec. 3.2, eqs. 2-4).

Model per frequency line ``omega_k`` (DESIGN.md section 4)::

    H(omega_k) = L_hat (Omega^2 - omega_k^2 I + j omega_k D_m)^{-1} R  +  H_up(omega_k)

with ``n_rigid`` rigid-body modes at ``omega = 0`` enforced a priori (their
response is ``-1/omega^2``), ``D_m`` modal (``diag(2 zeta_i omega_i)``) or a full
symmetric viscous matrix on the flexible block, and ``H_up`` an *upper residual*
for the modes above the band, which is part of the fit but not of the returned
:class:`~spatial_hinf.modal.ModalModel` (it is reported in :class:`ModalFit`):

- ``residual="constant"``: ``H_up = D_res``, a real constant per channel (the
  textbook upper residual: the quasi-static response of far-away modes);
- ``residual="pseudo-mode"`` (default): ``D_res + sum_u A_u g_u(omega)`` with
  ``n_upper`` damped pseudo-modes ``g_u = 1/(w_u^2 - w^2 + j w d_u)`` above the band
  (``w_u`` and ``d_u`` estimated, constrained above the top line) with *full-rank*
  real residue matrices ``A_u``. Measured on the benchmark, whose band ends at
  2170 Hz with the 7th and 8th modes at 2296 and 2382 Hz: the truncated truth
  alone leaves a weighted cost of 2.5e5, a constant residual 2.4e4 and biases the
  fit (rigid rows 4 % off, MAC 0.9945, noise ratio 18); one pseudo-mode gives
  noise ratio 1.93, two give 1.06 with every criterion met (three: 1.002 but the
  pseudo-modes become poorly determined and the iteration slow).

Algorithm
---------
1. **Start values from the data alone.** Poles from the peaks of the complex mode
   indicator function (the largest singular values of ``H`` per line) with
   half-power damping; residues by a weighted least-squares frequency-domain (LSFD) fit on
   that pole basis (one small real normal equation per channel); a rank-1 SVD of
   each flexible residue gives ``l_i r_i^T``, a least-squares fit of the rigid
   residue on the affine shapes gives the rigid input rows.
2. **Levenberg-Marquardt on the full structured model** (all of ``omega``,
   ``D_m``, ``R``, ``L_hat``, ``D_res``). The FRF is written on a pole basis:
   with the quadratic eigenpairs ``(lambda_r, v_r)`` of ``s^2 I + s D_m + Omega^2``,
   ``G(s) = sum_r v_r v_r^T / (a_r (s - lambda_r))``, and every derivative of
   ``H`` with respect to a parameter is, by partial fractions, a combination of the
   ``4 n_flex + 2`` functions ``1/(s - lambda_r)``, ``1/(s - lambda_r)^2``,
   ``-1/omega^2`` and ``1`` (plus ``g_u`` and its two derivatives per pseudo-mode).
   Hence the Gauss-Newton matrix ``J^T W J`` is assembled from per-channel
   *moment matrices* of these functions, at a cost of
   ``O(n_freq n_out n_in (3 n_flex)^2 / 2)`` per iteration and without ever forming
   the ``(2 n_freq n_out n_in) x n_par`` Jacobian. Every derivative is a
   real-rational function of ``s``, so on the real basis ``q, s q, q^2, s q^2`` of
   each conjugate pole pair (``q = 1/((s - lambda)(s - conj lambda))``; ``s q`` drops
   out for modal damping) its coefficients are real and only the real parts of the
   moments are needed. The ``L_hat`` rows and the
   residual rows are local to one output: the normal matrix is block-arrow
   shaped, and eliminating those blocks is exactly the variable projection of
   Golub & Pereyra (1973) in its Gauss-Newton (Kaufman) form -- the outputs enter
   only through one shared small system, so the cost is linear in ``n_out``.
   ``scipy.optimize.least_squares`` is not used because it needs the explicit
   Jacobian (about 1.3 M x 1100 entries for the benchmark). The per-mode scale
   ambiguity ``l_i r_i^T`` is removed by a penalty on the exact null directions
   (Woodbury update of the Schur solve) and a cost-neutral rebalancing after each
   step; iterations are capped by ``max_iter``.
3. **Lines that carry information first.** The first Levenberg-Marquardt stage
   runs on the lines near the start poles (at most a quarter half-bandwidth apart),
   all lines at the top of the band (where the upper residual shows) and every 8th
   line elsewhere, weighted by the number of lines each stands for;
   it stops at one statistical error of its own minimum. The second stage iterates
   on all lines until the remaining Gauss-Newton step is below a tenth of the
   estimate's statistical error (the noise-floor stopping rule of
   :func:`_levenberg_marquardt`), so "converged" means the fit has reached the
   noise floor, and the warning means that it has not.

Weights: ``"relative"`` divides each entry by the measured ``|H|`` (the error is
a relative error per entry); ``"variance"`` divides by the noise standard
deviation ``sqrt(frf.variance)`` (maximum likelihood for Gaussian noise);
``"none"`` leaves the residual unweighted (swamped by the ``1/omega^2`` rigid-body
region at low frequency -- not recommended).

Normalisation (only ``l_i r_i^T`` is identifiable for modal damping):
rigid-body shapes are exactly ``1, x - x_c, y - y_c`` (``rigid_shapes="affine"``,
``(x_c, y_c)`` the centre of the bounding box of ``frf.output_xy`` unless
``center=`` is given), so the rigid rows of ``R`` are in the same units as the
truth of :class:`~spatial_hinf.wafer_stage.WaferStage`. Flexible modes (modal
damping) have unit peak ``max_s |L_hat[s, i]| = 1`` with the largest-magnitude
entry positive. With ``damping="viscous"`` per-mode scaling is *not* free (it
would make ``D_m`` non-symmetric): the FRF fixes the scales only through the
weak damping coupling, and a Levenberg-Marquardt iteration creeps along that
valley for hundreds of steps. The viscous fit therefore constrains every
flexible mode to be *balanced*, ``rms(L_hat[:, i]) = rms(R[i, :])`` (for point
sensors and point forces spread over the stage this approximates mass
normalisation; on the benchmark the true mass-normalised modes are balanced
within about +-15 %), by projected steps and an exact retraction; signs as for
modal damping. The off-diagonal entries of ``D_m`` are then in these
coordinates.

References
----------
G. H. Golub and V. Pereyra, "The differentiation of pseudo-inverses and nonlinear
least squares problems whose variables separate", SIAM J. Numer. Anal. 10(2),
1973, doi:10.1137/0710036.
L. Kaufman, "A variable projection method for solving separable nonlinear least
squares problems", BIT 15, 1975, doi:10.1007/BF01932995.
K. Madsen, H. B. Nielsen, O. Tingleff, "Methods for non-linear least squares
problems", 2nd ed., IMM, DTU, 2004 (damping update and its start value).
P. Guillaume, P. Verboven, S. Vanlanduit, H. Van der Auweraer, B. Peeters,
"A poly-reference implementation of the least-squares complex frequency-domain
estimator", IMAC 2003 (the LSCF/LSFD baseline).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.signal

from ._validate import as_array, fail, readonly
from .errors import SolverError
from .modal import FrequencyResponse, ModalModel

__all__ = ["fit_modal", "ModalFit", "ModeFit"]

_DAMPING = ("modal", "viscous")
_WEIGHTS = ("relative", "variance", "none")
_RIGID = ("affine", "free")
_RESIDUAL = ("pseudo-mode", "constant", "none")


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class ModeFit:
    """One row of the per-mode table of a :class:`ModalFit`.

    Frequency and damping of one mode of paper eq. (2).

    Attributes
    ----------
    mode : int
        Mode index in the model (0-based; rigid-body modes first).
    kind : str
        ``"rigid"`` or ``"flexible"``.
    freq_hz : float
        Undamped natural frequency ``omega_i / (2 pi)`` in Hz (0 for rigid modes).
    zeta : float
        Damping ratio ``D_m[i, i] / (2 omega_i)`` (0 for rigid modes).
    error_without : float
        Overall relative FRF error of the fit with this mode's term removed
        (nothing re-estimated).
    contribution : float
        ``error_without - error``: how much the mode improves the fit.
    energy : float
        Share of the weighted energy of the fitted FRF carried by this mode's
        term alone (``||W H_i||^2 / sum_j ||W H_j||^2``).
    """

    mode: int
    kind: str
    freq_hz: float
    zeta: float
    error_without: float
    contribution: float
    energy: float


@dataclass(frozen=True)
class ModalFit:
    """Result of :func:`fit_modal`.

    Attributes
    ----------
    model : ModalModel
        The identified model of eqs. (2), (4) (``n_rigid`` rigid modes first,
        ``sensor_xy = frf.output_xy``, ``actuator_xy = frf.input_xy``). Does not
        contain the upper residual.
    modes : tuple of ModeFit
        Per-mode table (frequency, damping, fit contribution, energy share).
    error : float
        Overall relative FRF error ``sqrt(sum |W (H - H_fit)|^2 / sum |W H|^2)``
        with the fit's weights ``W`` (for ``weights="relative"``: the RMS relative
        error per entry), fit including the upper residual.
    channel_error : numpy.ndarray, shape (n_out, n_in)
        The same per channel.
    noise_ratio : float or None
        ``sqrt(mean(|H - H_fit|^2 / variance))``: 1 means the residual is at the
        noise level. ``None`` when ``frf.variance`` is not given.
    iterations : int
        Levenberg-Marquardt iterations of the last stage (on all lines).
    converged : bool
        Whether the iteration stopped at its noise floor: the remaining Gauss-Newton
        step is below a tenth of the estimate's statistical error (or no step can
        decrease the cost).
    residual : numpy.ndarray or None, shape (n_out, n_in)
        The real upper-residual matrix ``D_res`` (``None`` if not used).
    upper_modes : numpy.ndarray, shape (n_upper, 2)
        Pseudo-modes of the upper residual: rows ``(frequency in Hz, damping ratio)``
        (empty unless ``residual="pseudo-mode"``).
    upper_residues : numpy.ndarray, shape (n_upper, n_out, n_in)
        Their real (full-rank) residue matrices ``A_u``: the upper residual is
        ``D_res + sum_u A_u / (omega_u^2 - omega^2 + 2 j zeta_u omega_u omega)``.
    freq : numpy.ndarray
        Frequency lines (Hz) used by the fit.
    weights : str
        Weighting used.
    center : numpy.ndarray or None
        Reference point ``(x_c, y_c)`` of the affine rigid-body shapes.
    cost : float
        Final weighted least-squares cost ``sum |W (H - H_fit)|^2``.
    """

    model: ModalModel
    modes: tuple[ModeFit, ...]
    error: float
    channel_error: np.ndarray
    noise_ratio: float | None
    iterations: int
    converged: bool
    residual: np.ndarray | None
    freq: np.ndarray = field(repr=False)
    weights: str = "relative"
    center: np.ndarray | None = None
    cost: float = float("nan")
    upper_modes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    upper_residues: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)), repr=False)

    def predict(self, freq: np.ndarray | None = None, *, residual: bool = True) -> np.ndarray:
        """Fitted FRF ``(n_freq, n_out, n_in)``, with the upper residual by default.

        Parameters
        ----------
        freq : array_like, optional
            Frequencies in Hz (default: the lines of the fit).
        residual : bool
            Add the upper-residual matrix (if the fit used one).
        """
        f = self.freq if freq is None else as_array("freq", freq, ndim=1)
        H = self.model.frf(f)
        if residual and self.residual is not None:
            H = H + self.residual[None]
        if residual:
            w = 2 * np.pi * f[:, None, None]
            for (fu, zu), A in zip(self.upper_modes, self.upper_residues, strict=True):
                wu = 2 * np.pi * fu
                H = H + A[None] / (wu ** 2 - w ** 2 + 2j * zu * wu * w)
        return H


# ---------------------------------------------------------------- internal structures
@dataclass
class _State:
    """Parameters of the structured model (mutable, internal)."""

    wf: np.ndarray          # (nf,) undamped flexible omega, rad/s
    Dm: np.ndarray          # (nf, nf) flexible damping block
    R: np.ndarray           # (nm, nu), rigid rows first
    Lf: np.ndarray          # (ny, nf)
    Lr: np.ndarray          # (ny, nr)
    Dres: np.ndarray        # (ny, nu) (zeros if unused)
    pm: np.ndarray          # (n_pm, 2) pseudo-modes (omega_u, d_u) of the upper residual
    Au: np.ndarray          # (n_pm, ny, nu) their real residue matrices

    def copy(self) -> _State:
        return _State(self.wf.copy(), self.Dm.copy(), self.R.copy(), self.Lf.copy(),
                      self.Lr.copy(), self.Dres.copy(), self.pm.copy(), self.Au.copy())


@dataclass
class _Arrow:
    """Symmetric block-arrow matrix ``[[G, C], [C^T, blkdiag(L_o)]]`` (internal).

    The Gauss-Newton matrix of the fit: ``G`` couples the global parameters, ``C`` the
    global with each output's local ones, ``L[o]`` the local parameters of output ``o``
    (different outputs share no local parameter).
    """

    G: np.ndarray       # (ng, ng)
    C: np.ndarray       # (ng, ny * nl)
    L: np.ndarray       # (ny, nl, nl)

    def diag(self) -> np.ndarray:
        return np.concatenate([np.diag(self.G), np.einsum("oii->oi", self.L).ravel()])

    def scale(self, s: np.ndarray) -> None:
        """In place ``A <- S A S`` with ``S = diag(s)``."""
        ng = self.G.shape[0]
        sg, sl = s[:ng], s[ng:]
        self.G *= sg[:, None] * sg[None, :]
        self.C *= sg[:, None]
        self.C *= sl[None, :]
        sl3 = sl.reshape(self.L.shape[:2])
        self.L *= sl3[:, :, None] * sl3[:, None, :]

    def matvec(self, x: np.ndarray) -> np.ndarray:
        ng = self.G.shape[0]
        xg, xl = x[:ng], x[ng:]
        yl = np.einsum("oij,oj->oi", self.L, xl.reshape(self.L.shape[:2])).ravel()
        return np.concatenate([self.G @ xg + self.C @ xl, self.C.T @ xg + yl])

    def dense(self) -> np.ndarray:
        ng, (ny, nl, _) = self.G.shape[0], self.L.shape
        A = np.zeros((ng + ny * nl, ng + ny * nl))
        A[:ng, :ng], A[:ng, ng:], A[ng:, :ng] = self.G, self.C, self.C.T
        for o in range(ny):
            A[ng + o * nl:ng + (o + 1) * nl, ng + o * nl:ng + (o + 1) * nl] = self.L[o]
        return A


class _Problem:
    """Data, weights and the parameter layout of one fit."""

    def __init__(self, freq: np.ndarray, H: np.ndarray, W2: np.ndarray, nr: int, nf: int,
                 viscous: bool, free_rigid: bool, use_res: bool, n_pm: int = 0,
                 free_pm: bool = True) -> None:
        self.freq = freq
        self.w = 2 * np.pi * freq
        self.s = 1j * self.w
        self.H = H
        self.W2 = W2
        self.nr, self.nf = nr, nf
        self.ny, self.nu = H.shape[1], H.shape[2]
        self.viscous = viscous
        self.free_rigid = free_rigid
        self.use_res = use_res
        self.n_pm = n_pm
        self.free_pm = free_pm and n_pm > 0   # pseudo-mode poles estimated (else fixed)
        if viscous:
            self.dpairs = [(i, j) for i in range(nf) for j in range(i, nf)]
        else:
            self.dpairs = [(i, i) for i in range(nf)]
        self.n_glob = nf + len(self.dpairs) + (nr + nf) * self.nu + 2 * n_pm * self.free_pm
        self.n_loc = nf + (nr if free_rigid else 0) + (self.nu if use_res else 0) + n_pm * self.nu
        self.n_par = self.n_glob + self.ny * self.n_loc
        self.Wsum = float(np.sum(W2 * np.abs(H) ** 2))

    # -- packing
    def pack(self, st: _State) -> np.ndarray:
        d = np.array([st.Dm[i, j] for i, j in self.dpairs])
        loc = [st.Lf]
        if self.free_rigid:
            loc.append(st.Lr)
        if self.use_res:
            loc.append(st.Dres)
        loc.extend(st.Au[: self.n_pm])
        pm = st.pm[: self.n_pm].ravel() if self.free_pm else np.zeros(0)
        return np.concatenate([st.wf, d, st.R.ravel(), pm, np.hstack(loc).ravel()])

    def unpack(self, x: np.ndarray, ref: _State) -> _State:
        nf, nr, nu, ny = self.nf, self.nr, self.nu, self.ny
        i = 0
        wf = x[i:i + nf].copy()
        i += nf
        Dm = np.zeros((nf, nf))
        for (a, b), v in zip(self.dpairs, x[i:i + len(self.dpairs)], strict=True):
            Dm[a, b] = Dm[b, a] = v
        i += len(self.dpairs)
        R = x[i:i + (nr + nf) * nu].reshape(nr + nf, nu).copy()
        i += (nr + nf) * nu
        npm = self.n_pm
        pm = ref.pm.copy()
        if self.free_pm:
            pm = x[i:i + 2 * npm].reshape(npm, 2).copy()
            i += 2 * npm
        loc = x[i:].reshape(ny, self.n_loc)
        Lf = loc[:, :nf].copy()
        j = nf
        Lr = ref.Lr.copy()
        if self.free_rigid:
            Lr = loc[:, j:j + nr].copy()
            j += nr
        Dres = np.zeros((ny, nu))
        if self.use_res:
            Dres = loc[:, j:j + nu].copy()
            j += nu
        Au = loc[:, j:j + npm * nu].reshape(ny, npm, nu).transpose(1, 0, 2).copy()
        return _State(wf, Dm, R, Lf, Lr, Dres, pm, Au)

    def gauge(self, st: _State) -> np.ndarray:
        """Directions ``(n_par, n_g)`` along which the FRF is invariant to first order.

        Per flexible mode ``L[:, i] -> L[:, i] (1 + e)``, ``R[i] -> R[i] (1 - e)`` (exact for
        modal damping; with viscous damping only the common scale is exact and the
        per-mode ones are weakly identified, see :func:`_balance`); for free rigid shapes
        ``L_r -> L_r (I + E)``, ``R_r -> (I - E) R_r``.
        """
        nf, nr = self.nf, self.nr
        zero = _State(np.zeros(nf), np.zeros((nf, nf)), np.zeros_like(st.R),
                      np.zeros_like(st.Lf), np.zeros_like(st.Lr), np.zeros_like(st.Dres),
                      np.zeros_like(st.pm), np.zeros_like(st.Au))
        dirs = []
        groups = [[i] for i in range(nf)]
        for grp in groups if nf else []:
            z = zero.copy()
            z.Lf[:, grp] = st.Lf[:, grp]
            z.R[[nr + i for i in grp]] = -st.R[[nr + i for i in grp]]
            dirs.append(self.pack(z))
        if self.free_rigid:
            for a in range(nr):
                for b in range(nr):
                    z = zero.copy()
                    z.Lr[:, b] = st.Lr[:, a]
                    z.R[a] = -st.R[b]
                    dirs.append(self.pack(z))
        return np.column_stack(dirs) if dirs else np.zeros((self.n_par, 0))

    # -- model on the pole basis
    def poles(self, st: _State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Quadratic eigenpairs ``(lam, V, a)``: ``G(s) = V diag(1/(a (s - lam))) V^T``."""
        nf = self.nf
        if nf == 0:
            return np.zeros(0, complex), np.zeros((0, 0), complex), np.zeros(0, complex)
        A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-np.diag(st.wf ** 2), -st.Dm]])
        lam, X = np.linalg.eig(A)
        V = X[:nf]
        a = 2 * lam * np.einsum("ir,ir->r", V, V) + np.einsum("ir,ij,jr->r", V, st.Dm, V)
        return lam, V, a

    def basis(self, lam: np.ndarray, pm: np.ndarray) -> np.ndarray:
        """``(n_freq, 4 nf + 2 + 3 n_pm)``: ``1/(s - lam_r)``, ``1/(s - lam_r)^2``,
        ``-1/w^2``, ``1``, then per pseudo-mode ``g_u = 1/(w_u^2 - w^2 + j w d_u)`` and its
        derivatives with respect to ``w_u`` and ``d_u``."""
        w = self.w[:, None]
        b1 = 1.0 / (self.s[:, None] - lam[None, :])
        gu = 1.0 / (pm[None, :, 0] ** 2 - w ** 2 + 1j * w * pm[None, :, 1])
        return np.hstack([b1, b1 ** 2, (-1.0 / w ** 2).astype(complex),
                          np.ones((self.w.size, 1), complex), gu,
                          -2 * pm[None, :, 0] * gu ** 2, -1j * w * gu ** 2])

    def real_basis(self, lam: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Real-rational basis ``Br`` and the map ``T`` with ``B = Br T`` (``T`` complex).

        The model and every derivative with respect to a real parameter are real-rational
        functions of ``s`` (``F(conj s) = conj F(s)``), so their pole-basis coefficients
        on ``lam_r`` and ``conj(lam_r)`` are conjugate. Pairing each pole ``x`` with a
        partner ``y`` that makes ``q = 1/((s - x)(s - y))`` real-rational (its conjugate,
        or another real pole), ``1/(s - x) = (s - y) q`` and
        ``1/(s - x)^2 = q + y (y - x) q^2 + (x - y) s q^2`` (using
        ``s^2 q^2 = q + (x + y) s q^2 - x y q^2``): the four functions
        ``q, s q, q^2, s q^2`` span the pair's space and carry *real* coefficients. With
        real coefficients ``c`` the Gauss-Newton matrix is ``c^T Re(Br^H W Br) c``: only
        the real part of the moment matrices is needed (one real product instead of two).
        For modal damping each pair is one mode with the model term ``l r^T q`` and the
        derivatives ``-2 omega l r^T q^2`` and ``-l r^T s q^2``: the coefficient of
        ``s q`` vanishes identically and that function is left out (3 functions per mode).
        """
        n2 = lam.size
        used = np.zeros(n2, bool)
        pairs = []
        for r in np.argsort(-lam.imag):      # poles with positive imaginary part first
            if used[r]:
                continue
            used[r] = True
            cand = np.flatnonzero(~used)
            if lam[r].imag > 0:
                b = cand[np.argmin(np.abs(lam[cand] - lam[r].conj()))]
            else:                            # real poles pair among themselves
                b = cand[np.argmin(np.abs(lam[cand].imag) + np.abs(lam[cand] - lam[r]))]
            used[b] = True
            pairs.append((r, b))
        keep = (0, 2, 3) if not self.viscous else (0, 1, 2, 3)
        nk = len(keep)
        nb = nk * len(pairs) + B.shape[1] - 2 * n2
        T = np.zeros((nb, B.shape[1]), complex)
        s = self.s
        cols = []
        for j, (a, b) in enumerate(pairs):
            q = 1.0 / ((s - lam[a]) * (s - lam[b]))
            fun = (q, s * q, q * q, s * q * q)
            for x, y in ((a, b), (b, a)):
                full = np.zeros((4, 2), complex)
                full[0, 0], full[1, 0] = -lam[y], 1.0                      # 1/(s - x)
                full[0, 1] = 1.0                                            # 1/(s - x)^2
                full[2, 1], full[3, 1] = lam[y] * (lam[y] - lam[x]), lam[x] - lam[y]
                T[nk * j:nk * (j + 1), x] = full[keep, 0]
                T[nk * j:nk * (j + 1), n2 + x] = full[keep, 1]
            cols.extend(fun[k] for k in keep)
        rest = np.arange(2 * n2, B.shape[1])
        T[nk * len(pairs) + np.arange(rest.size), rest] = 1.0
        Br = np.column_stack(cols + [B[:, rest]]) if cols else B[:, rest].copy()
        return Br, T

    def model_coef(self, st: _State, lam, V, a) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Model coefficients ``C[o, u, p]`` on the basis, ``P = L V / a``, ``Q = R^T V / a``."""
        n2 = lam.size
        P = (st.Lf @ V) / a[None, :]                       # (ny, 2nf)
        Q = (st.R[self.nr:].T @ V) / a[None, :]            # (nu, 2nf)
        npm = self.n_pm
        C = np.zeros((self.ny, self.nu, 2 * n2 + 2 + 3 * npm), complex)
        C[:, :, :n2] = P[:, None, :] * (Q * a[None, :])[None, :, :]
        C[:, :, 2 * n2] = st.Lr @ st.R[:self.nr]
        C[:, :, 2 * n2 + 1] = st.Dres
        C[:, :, 2 * n2 + 2:2 * n2 + 2 + npm] = st.Au.transpose(1, 2, 0)
        return C, P, Q

    def predict(self, st: _State) -> np.ndarray:
        lam, V, a = self.poles(st)
        C, _, _ = self.model_coef(st, lam, V, a)
        Br, T = self.real_basis(lam, self.basis(lam, st.pm))
        return self.evaluate(Br, T, C)

    def evaluate(self, Br: np.ndarray, T: np.ndarray, C: np.ndarray) -> np.ndarray:
        """FRF ``(n_freq, ny, nu)`` of pole-basis coefficients ``C`` via the real basis.

        The coefficients ``Re(C T^T)`` on the real basis are real, and that basis is
        smaller than the pole basis.
        """
        Cr = np.real(C.reshape(-1, C.shape[2]) @ T.T).T
        return (Br @ Cr.astype(complex)).reshape(-1, self.ny, self.nu)

    def residual(self, st: _State) -> tuple[np.ndarray, float]:
        """Residual ``H - H_fit`` and the weighted cost ``sum W2 |r|^2``."""
        r = self.H - self.predict(st)
        return r, _wsum(self.W2, r)

    # -- Gauss-Newton system
    def normal_equations(self, st: _State, r: np.ndarray | None = None
                         ) -> tuple[_Arrow, np.ndarray, float]:
        """``(J^T W J, J^T W r, cost)`` assembled from moment matrices.

        ``J^T W J`` is returned as its blocks (:class:`_Arrow`): global-global,
        global-local and the per-output local blocks; the output-output blocks vanish.

        ``r``: the residual at ``st`` if already known (from :meth:`residual`).
        """
        nf, nr, nu, ny = self.nf, self.nr, self.nu, self.ny
        lam, V, a = self.poles(st)
        n2 = lam.size
        C, P, Q = self.model_coef(st, lam, V, a)
        B = self.basis(lam, st.pm)
        npb = B.shape[1]
        rig, con = 2 * n2, 2 * n2 + 1
        Br, T = self.real_basis(lam, B)
        nb = Br.shape[1]
        if r is None:
            r = self.H - self.evaluate(Br, T, C)
        Wr = self.W2 * r
        cost = float(np.vdot(r, Wr).real)
        # ---- Jacobian coefficients of the pole parameters, blocks[a, o, u, p] (pole basis)
        E = lam[:, None] - lam[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            E = np.where(np.abs(E) > 1e-12 * np.abs(lam).max(initial=1.0), 1.0 / E, 0.0)
        blocks = []
        if nf:
            # what[theta, r, t] = v_r^T dZhat v_t, c(s) = 1 (omega) or s (damping)
            w_om = np.einsum("n,nr,nt->nrt", 2 * st.wf, V, V)
            w_d = np.array([np.outer(V[i], V[j]) + (np.outer(V[j], V[i]) if i != j else 0)
                            for i, j in self.dpairs]).reshape(-1, n2, n2)
            for what, cs in ((w_om, False), (w_d, True)):
                WE = what * E[None]
                t1 = P[None, :, None, :] * np.einsum("aqt,ut->auq", WE, Q)[:, None, :, :]
                t2 = Q[None, None, :, :] * np.einsum("arq,or->aoq",
                                                     what * E.T[None], P)[:, :, None, :]
                S = t1 + t2
                X = P[None, :, None, :] * np.einsum("aqq->aq", what)[:, None, None, :] \
                    * Q[None, None, :, :]
                cg = np.zeros((what.shape[0], ny, nu, npb), complex)
                if cs:
                    cg[..., :n2] = -(lam * S + X)
                    cg[..., n2:2 * n2] = -(lam * X)
                else:
                    cg[..., :n2] = -S
                    cg[..., n2:2 * n2] = -X
                blocks.append(cg)
        # pole (and pseudo-mode) coefficients Cp[a, o, u, p] on the real basis
        npm = self.n_pm
        for k in range(npm if self.free_pm else 0):
            c = np.zeros((2, ny, nu, npb), complex)
            c[0, :, :, 2 * n2 + 2 + npm + k] = st.Au[k]
            c[1, :, :, 2 * n2 + 2 + 2 * npm + k] = st.Au[k]
            blocks.append(c)
        n_pole = nf + len(self.dpairs)
        Cp = (np.real(np.concatenate(blocks, axis=0) @ T.T) if blocks
              else np.zeros((0, ny, nu, nb)))
        # R rows (rigid then flexible): R[m, u] acts on input u only, with coefficients
        # cR[m, o, p] that are the same for every input
        cR = np.zeros((nr + nf, ny, npb), complex)
        cR[:nr, :, rig] = st.Lr.T
        if nf:
            cR[nr:, :, :n2] = P[None, :, :] * V[:, None, :]
        cR = np.real(cR @ T.T)
        # ---- real-rational basis (see real_basis): real coefficients and moments
        # moments M[c, p, q] = Re sum_k W2[k, c] conj(Br_p) Br_q ; N[c, p] = Re sum conj(Br_p) W2 r
        iu = np.triu_indices(nb)
        Bre, Bim = np.ascontiguousarray(Br.real), np.ascontiguousarray(Br.imag)
        BB = np.empty((Br.shape[0], iu[0].size))
        j = 0
        for p in range(nb):     # row p of the upper triangle: columns p..nb-1
            np.multiply(Bre[:, p:p + 1], Bre[:, p:], out=BB[:, j:j + nb - p])
            BB[:, j:j + nb - p] += Bim[:, p:p + 1] * Bim[:, p:]
            j += nb - p
        Mt = self.W2.reshape(self.W2.shape[0], -1).T @ BB
        M = np.zeros((ny * nu, nb, nb))
        M[:, iu[0], iu[1]] = Mt
        M[:, iu[1], iu[0]] = Mt
        M = M.reshape(ny, nu, nb, nb)
        N = np.real(Br.conj().T @ Wr.reshape(Wr.shape[0], -1)).T.reshape(ny, nu, nb)
        # ---- local (per-output) coefficients Cl[j, u, p], identical for every output
        cl = [np.zeros((nf, nu, npb), complex)]
        if nf:
            cl[0][:, :, :n2] = V[:, None, :] * Q[None, :, :]
        if self.free_rigid:
            c = np.zeros((nr, nu, npb), complex)
            c[:, :, rig] = st.R[:nr]
            cl.append(c)
        if self.use_res:
            c = np.zeros((nu, nu, npb), complex)
            c[np.arange(nu), np.arange(nu), con] = 1.0
            cl.append(c)
        for k in range(npm):
            c = np.zeros((nu, nu, npb), complex)
            c[np.arange(nu), np.arange(nu), 2 * n2 + 2 + k] = 1.0
            cl.append(c)
        Cl = np.real(np.concatenate(cl, axis=0) @ T.T)

        ng, nl = self.n_glob, self.n_loc
        GG = np.zeros((ng, ng))
        g = np.zeros(self.n_par)
        # global-global and global-local, exploiting that an R[m, u] parameter only acts
        # on input u: per input, only the pole, pseudo-mode and that input's R rows are
        # active (small per-channel GEMMs, below BLAS threading thresholds)
        r0 = n_pole
        GL = np.zeros((ng, ny, nl))
        LL = np.zeros((ny, nl, nl))
        for u in range(nu):
            act = np.concatenate([np.arange(n_pole), r0 + np.arange(nr + nf) * nu + u,
                                  np.arange(r0 + (nr + nf) * nu, ng)])
            # the active coefficients of input u (same order as act): (o, a, p)
            Cu = np.concatenate([Cp[:n_pole, :, u], cR, Cp[n_pole:, :, u]])
            Cu = np.ascontiguousarray(Cu.transpose(1, 0, 2))
            Tu = np.matmul(Cu, M[:, u])                                       # (o, a, q)
            GG[np.ix_(act, act)] += (Tu.transpose(1, 0, 2).reshape(act.size, -1)
                                     @ Cu.transpose(0, 2, 1).reshape(-1, act.size))
            g[act] += Cu.transpose(1, 0, 2).reshape(act.size, -1) @ N[:, u, :].reshape(-1)
            Clu = np.ascontiguousarray(Cl[:, u, :])                            # (j, q)
            GL[act] += (Tu @ Clu.T).transpose(1, 0, 2)
            LL += np.matmul(Clu, M[:, u]) @ Clu.T           # local-local, block diagonal
        g[ng:] = np.einsum("jup,oup->oj", Cl, N, optimize=True).ravel()
        return _Arrow(GG, GL.reshape(ng, ny * nl), LL), g, cost


# -------------------------------------------------------------------------- helpers
def _wsum(W2: np.ndarray, r: np.ndarray) -> float:
    """``sum W2 |r|^2`` in one pass (``r`` viewed as interleaved real and imaginary parts)."""
    rv = np.ascontiguousarray(r).view(float).reshape(-1, 2)
    return float(np.ravel(W2) @ np.einsum("ij,ij->i", rv, rv))


def _weights(frf: FrequencyResponse, H: np.ndarray, sel: np.ndarray, weights: str) -> np.ndarray:
    if weights == "relative":
        mag = np.abs(H)
        floor = 1e-6 * np.median(mag, axis=0, keepdims=True) + 1e-300
        return 1.0 / np.maximum(mag, floor) ** 2
    if weights == "variance":
        if frf.variance is None:
            raise fail("weights", "'relative' or 'none' when frf.variance is not given",
                       "'variance'")
        v = np.asarray(frf.variance)[sel]
        if np.any(v <= 0):
            raise fail("frf.variance", "positive variances for weights='variance'",
                       f"{int(np.sum(v <= 0))} non-positive entries")
        return 1.0 / v
    return np.ones(H.shape)


def _find_poles(freq: np.ndarray, H: np.ndarray, nf: int) -> tuple[np.ndarray, np.ndarray]:
    """CMIF peaks with half-power damping (start values from the data alone).

    Peaks of the three largest singular values of ``H`` per line (prominence
    >= 3 dB for the largest, >= 6 dB for the others: a mode whose residue is nearly
    orthogonal to the dominant direction only shows in a lower curve); a peak of a
    lower curve counts only where that curve is within 26 dB of the largest, and
    peaks closer than 1.5 % in frequency are
    one resonance. The ``nf`` most prominent resonances are kept.
    """
    # singular values from the eigenvalues of the smaller Gram matrix H^H H or H H^H
    # (only the largest three are used, far above the squaring's rounding level)
    G = np.conj(np.swapaxes(H, 1, 2)) @ H if H.shape[2] <= H.shape[1] \
        else H @ np.conj(np.swapaxes(H, 1, 2))
    sv_all = np.sqrt(np.maximum(np.linalg.eigvalsh(G)[:, ::-1], 0.0))
    cand = []
    for j in range(min(3, sv_all.shape[1])):
        dbj = 20 * np.log10(np.maximum(sv_all[:, j], 1e-300))
        pk, props = scipy.signal.find_peaks(dbj, prominence=3.0 if j == 0 else 6.0)
        for k, p in zip(pk, props["prominences"], strict=True):
            if sv_all[k, j] >= 0.05 * sv_all[k, 0]:
                cand.append((p, k, j))
    cand.sort(key=lambda c: -c[0])
    chosen: list[tuple[float, int, int]] = []
    for c in cand:
        if all(abs(freq[c[1]] - freq[q[1]]) > 0.015 * freq[c[1]] for q in chosen):
            chosen.append(c)
    if len(chosen) < nf:
        raise fail("n_flex", f"at most {len(chosen)} (clear resonances found in the band: "
                   f"{len(chosen)}, CMIF peaks); narrow freq_range, "
                   "lower n_flex or pass init=", nf)
    chosen = sorted(chosen[:nf], key=lambda c: c[1])
    fpk, zeta = [], []
    for _, k, j in chosen:
        db = 20 * np.log10(np.maximum(sv_all[:, j], 1e-300))
        fk = freq[k]
        if 0 < k < freq.size - 1:   # parabolic refinement of the peak
            y0, y1, y2 = db[k - 1:k + 2]
            den = y0 - 2 * y1 + y2
            d = 0.5 * (y0 - y2) / den if den < 0 else 0.0
            fk = fk + np.clip(d, -1, 1) * 0.5 * (freq[k + 1] - freq[k - 1])
        half = db[k] - 3.0103
        lo = k
        while lo > 0 and db[lo] > half:
            lo -= 1
        hi = k
        while hi < freq.size - 1 and db[hi] > half:
            hi += 1
        z = 0.01
        if db[lo] <= half and db[hi] <= half and hi > lo:
            f1 = np.interp(half, [db[lo], db[lo + 1]], [freq[lo], freq[lo + 1]])
            f2 = np.interp(half, [db[hi], db[hi - 1]], [freq[hi], freq[hi - 1]])
            z = float(np.clip((f2 - f1) / (2 * fk), 1e-4, 0.3))
        fpk.append(fk)
        zeta.append(z)
    return 2 * np.pi * np.asarray(fpk), np.asarray(zeta)


def _informative_lines(freq: np.ndarray, wf: np.ndarray, zeta: np.ndarray,
                       w_upper: float | None = None, halfwidths: float = 3.0,
                       per_halfwidth: int = 4, decimate: int = 8
                       ) -> tuple[np.ndarray, np.ndarray] | None:
    """Lines for the first Levenberg-Marquardt stage and their quadrature weights.

    The frequency and damping of a lightly damped mode are determined by the lines
    within a few half-power half-bandwidths ``zeta_i omega_i`` of its resonance, where
    the response changes on that scale; elsewhere the model is smooth in frequency.
    A sum over lines is approximated by a subset, each kept line weighted by the
    number of lines it stands for (rectangle rule): within ``halfwidths``
    half-bandwidths of a start pole the spacing is at most
    ``zeta_i omega_i / per_halfwidth`` (every line if the grid is coarser), elsewhere
    every ``decimate``-th line; the band edges are kept, and with ``w_upper`` (the
    lowest pseudo-mode start above the band, rad/s) every line within its distance
    below the top of the band, where the weakly determined upper residual is
    seen (decimating them leaves its pseudo-modes far from where all lines put
    them, and the approach along that nonlinear valley is slow). The fit on these lines
    reaches the neighbourhood of the minimum at a fraction of the cost; the final
    iterations use every line. Returns ``None`` when the selection would not be much
    smaller than the band.
    """
    n = freq.size
    f = 2 * np.pi * freq
    df = float(np.median(np.diff(f))) if n > 1 else 0.0
    stride = np.full(n, decimate)
    for w, z in zip(wf, zeta, strict=True):
        near = np.abs(f - w) <= max(halfwidths * z * w, 3 * df)
        local = max(1, int(z * w / per_halfwidth / df)) if df > 0 else 1
        stride[near] = np.minimum(stride[near], local)
    if w_upper is not None:
        stride[f >= f[-1] - (w_upper - f[-1])] = 1
    idx, mult = [], []
    k = 0
    while k < n - 1:
        step = int(min(stride[k], n - 1 - k))
        idx.append(k)
        mult.append(step)
        k += step
    idx.append(n - 1)       # the top line (the pseudo-modes are constrained above it)
    mult.append(1)
    if len(idx) > 0.5 * n:
        return None
    return np.asarray(idx), np.asarray(mult, float)


def _init_from(init: Any, nf: int) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(init, ModalModel):
        om = np.asarray(init.omega[init.n_rigid:])
        D = init.damping_matrix[init.n_rigid:, init.n_rigid:]
        zeta = np.diag(D) / (2 * np.where(om > 0, om, 1.0))
    elif isinstance(init, Mapping):
        if "omega" not in init or "zeta" not in init:
            raise fail("init", "a dict with keys 'omega' (rad/s) and 'zeta'", sorted(init))
        om = as_array("init['omega']", init["omega"], ndim=1)
        zeta = as_array("init['zeta']", init["zeta"], shape=(om.size,))
    else:
        raise fail("init", "None, a ModalModel or a dict with 'omega' and 'zeta'",
                   type(init).__name__)
    om = np.asarray(om, float)
    om = om[om > 0] if om.size > nf else om
    if om.size != nf or np.any(om <= 0) or np.any(zeta < 0):
        raise fail("init", f"{nf} positive flexible frequencies and non-negative zeta",
                   f"{om.size} frequencies")
    return om.copy(), np.asarray(zeta, float)[-nf:].copy()


def _rigid_shapes(xy: np.ndarray, nr: int, center: np.ndarray) -> np.ndarray:
    cols = [np.ones(xy.shape[0]), xy[:, 0] - center[0], xy[:, 1] - center[1]]
    return np.column_stack(cols[:nr])


def _check_rigid_resolvable(xy: np.ndarray, nr: int, center: np.ndarray) -> None:
    """Refuse sensor layouts on which the affine rigid shapes are linearly dependent.

    Only the rigid rows ``R_rig`` are fitted, from ``L_rig R_rig``; with ``L_rig`` of rank
    below ``nr`` (every sensor at one point, or, for three rigid modes, all on one line)
    part of ``R_rig`` is invisible in the data and the fit would return it as zero.
    """
    sv = np.linalg.svd(_rigid_shapes(xy, nr, center), compute_uv=False)
    rank = int(np.sum(sv > 1e-8 * sv[0]))
    if rank < nr:
        raise fail("frf.output_xy", f"sensor positions that resolve the {nr} affine rigid-body "
                   f"shapes (1, x - x_c, y - y_c: at least {nr} sensors, not all on one line)",
                   f"rigid shapes of rank {rank} on {xy.shape[0]} sensor(s)")


def _lsfd(prob: _Problem, wf: np.ndarray, zeta: np.ndarray, Lr: np.ndarray,
          free_rigid: bool, pm: np.ndarray) -> _State:
    """Weighted LSFD with fixed modal poles, then rank-1 residues (start values)."""
    nf, nr, ny, nu = prob.nf, prob.nr, prob.ny, prob.nu
    w = prob.w
    cols = [1.0 / (wf[None, :] ** 2 - w[:, None] ** 2 + 2j * zeta * wf * w[:, None])]
    if nr:
        cols.append((-1.0 / w ** 2)[:, None] + 0j)
    if prob.use_res:
        cols.append(np.ones((w.size, 1), complex))
    if prob.n_pm:
        cols.append(1.0 / (pm[None, :, 0] ** 2 - w[:, None] ** 2
                           + 1j * w[:, None] * pm[None, :, 1]))
    B = np.hstack(cols)
    npb = B.shape[1]
    W2c = prob.W2.reshape(w.size, -1)
    # real parts of the moments only (the residues are real), upper triangle
    iu = np.triu_indices(npb)
    BB = B.real[:, iu[0]] * B.real[:, iu[1]] + B.imag[:, iu[0]] * B.imag[:, iu[1]]
    M = np.zeros((W2c.shape[1], npb, npb))
    M[:, iu[0], iu[1]] = M[:, iu[1], iu[0]] = W2c.T @ BB         # (c, p, q)
    N = np.real(B.conj().T @ (W2c * prob.H.reshape(w.size, -1))).T
    scale = np.sqrt(np.maximum(np.einsum("cpp->cp", M), 1e-300))
    Ms = M / scale[:, :, None] / scale[:, None, :] + 1e-12 * np.eye(npb)
    X = np.linalg.solve(Ms, (N / scale)[..., None])[..., 0] / scale   # (c, p)
    X = X.reshape(ny, nu, npb)
    Lf = np.zeros((ny, nf))
    Rf = np.zeros((nf, nu))
    for i in range(nf):
        U, S, Vt = np.linalg.svd(X[:, :, i], full_matrices=False)
        Lf[:, i] = U[:, 0] * np.sqrt(S[0])
        Rf[i] = Vt[0] * np.sqrt(S[0])
    Rr = np.zeros((nr, nu))
    if nr:
        Arig = X[:, :, nf]
        if free_rigid:
            U, S, Vt = np.linalg.svd(Arig, full_matrices=False)
            Lr = U[:, :nr] * np.sqrt(S[:nr])
            Rr = np.sqrt(S[:nr])[:, None] * Vt[:nr]
        else:
            Rr = np.linalg.lstsq(Lr, Arig, rcond=None)[0]
    j = nf + (1 if nr else 0)
    Dres = np.zeros((ny, nu))
    if prob.use_res:
        Dres = X[:, :, j].copy()
        j += 1
    Au = X[:, :, j:j + prob.n_pm].transpose(2, 0, 1).copy()
    return _State(wf.copy(), np.diag(2 * zeta * wf), np.vstack([Rr, Rf]), Lf, Lr, Dres,
                  pm.copy(), Au)


def _balance(st: _State) -> None:
    """Per-mode scaling with rms(L column) == rms(R row) (in place)."""
    for i in range(st.wf.size):
        lr = np.sqrt(np.mean(st.Lf[:, i] ** 2))
        rr = np.sqrt(np.mean(st.R[-st.wf.size + i] ** 2))
        if lr > 0 and rr > 0:
            c = np.sqrt(rr / lr)
            st.Lf[:, i] *= c
            st.R[-st.wf.size + i] /= c


def _solve_arrow(A: _Arrow, B: np.ndarray, ng: int, ny: int, nl: int,
                 lam: float = 0.0) -> np.ndarray:
    """Solve ``(A + lam I) X = B`` for the block-arrow normal matrix (global + per-output).

    The per-output blocks are eliminated (Schur complement): that is the variable
    projection of the output-local parameters, at a cost linear in ``n_out``.
    """
    Agg = A.G + lam * np.eye(ng)
    Agl = A.C.reshape(ng, ny, nl).transpose(1, 0, 2)                   # (o, g, l)
    All = A.L + lam * np.eye(nl)                                        # (o, l, l)
    Bg, Bl = B[:ng], B[ng:].reshape(ny, nl, -1)                         # (g, k), (o, l, k)
    rhs = np.concatenate([Agl.transpose(0, 2, 1), Bl], axis=2)          # (o, l, g + k)
    X = np.linalg.solve(All, rhs)
    Y, Z = X[:, :, :ng], X[:, :, ng:]
    Agl2 = A.C                                                          # (g, o l)
    S = Agg - Agl2 @ Y.reshape(ny * nl, ng)
    xg = np.linalg.solve(S, Bg - Agl2 @ Z.reshape(ny * nl, -1))
    xl = Z - Y @ xg
    return np.vstack([xg, xl.reshape(ny * nl, -1)])


# Noise-floor stopping rule of the Levenberg-Marquardt iteration (see _levenberg_marquardt):
# the remaining Gauss-Newton step must be shorter than this fraction of the statistical
# uncertainty of the estimate, measured in the metric of J^T W J.
_STEP_TOL = 0.1
# the same for weights="none" (see fit_modal: the noise estimate does not apply there)
_STEP_TOL_UNWEIGHTED = 1e-4
# Directions whose curvature in the Marquardt-scaled J^T W J is below this (relative to the
# unit diagonal) have a standard deviation over 1000 times that of a single parameter:
# the data do not determine them (e.g. two upper-residual pseudo-modes that merge), and
# the stopping rule measures the remaining step in the determined directions only.
_UNRESOLVED = 1e-6


def _lm_step(A: _Arrow, gs: np.ndarray, Z: np.ndarray, lam: float,
             prob: _Problem) -> tuple[np.ndarray, float]:
    """Damped step ``(A + lam I + Z Z^T)^{-1} gs`` and its predicted cost decrease.

    The gauge penalty ``Z Z^T`` is applied by the Woodbury identity so that the
    block-arrow structure of ``A`` (variable projection of the outputs) is kept.
    """
    X = _solve_arrow(A, np.column_stack([gs, Z]), prob.n_glob, prob.ny, prob.n_loc, lam)
    step, KZ = X[:, 0], X[:, 1:]
    if Z.shape[1]:
        step = step - KZ @ np.linalg.solve(np.eye(Z.shape[1]) + Z.T @ KZ, Z.T @ step)
    if not np.all(np.isfinite(step)):
        raise np.linalg.LinAlgError("non-finite step")
    pred = float(2 * step @ gs - step @ A.matvec(step) - np.sum((Z.T @ step) ** 2))
    return step, pred


def _levenberg_marquardt(prob: _Problem, st: _State, max_iter: int,
                         step_tol: float = _STEP_TOL, unresolved: float = _UNRESOLVED
                         ) -> tuple[_State, int, bool, float]:
    """Bounded Levenberg-Marquardt with Marquardt (diagonal) scaling.

    Damping as in Madsen, Nielsen & Tingleff (2004), with the initial
    ``lambda = 1e-6`` they recommend when the start is believed close to the
    minimum (here: the LSFD start on CMIF poles); after an accepted step ``lambda``
    shrinks tenfold when the gain ratio exceeds 0.5 (Marquardt's factor) and follows
    Nielsen's rule otherwise; it doubles progressively on rejection.

    Stopping rule at the noise floor: with ``p`` identifiable parameters (gauge
    directions excluded), ``nu = n_residuals - p`` degrees of freedom and the
    residual variance estimate ``sigma^2 = cost / nu``, the estimate's error ``e``
    has ``E[e^T J^T W J e] = p sigma^2``. The iteration has converged when the
    Gauss-Newton step from the current point (whose length in that metric is its
    predicted cost decrease) is shorter than ``step_tol`` times that statistical
    error, ``pred <= step_tol^2 p cost / nu``: further steps would move the
    parameters by a small fraction of their standard deviation. For noise-free
    data ``cost`` is the model error itself and the rule asks for a relative cost
    decrease below ``step_tol^2 p / nu``, i.e. the rounding floor. The step is
    measured with the damping ``unresolved`` (default ``_UNRESOLVED``): directions
    the data leave undetermined (scaled curvature below ``1e-6``) do not count. A
    step that no damping can make decrease the cost also ends the iteration (a
    local minimum).

    References
    ----------
    K. Madsen, H. B. Nielsen, O. Tingleff, "Methods for non-linear least squares
    problems", 2nd ed., IMM, DTU, 2004, sec. 3.2.
    """
    st = st.copy()
    _balance(st)
    x = prob.pack(st)
    JTJ, g, cost = prob.normal_equations(st)
    lam_lm, nu_lm = 1e-6, 2.0
    converged = False
    it = 0
    n_res = 2 * prob.H.size
    while it < max_iter:
        it += 1
        dj = JTJ.diag()
        d = np.sqrt(np.maximum(dj, 1e-30 * max(dj.max(), 1e-300)))
        A = JTJ       # scaled in place: A = D^-1 JTJ D^-1 (JTJ is not needed afterwards)
        A.scale(1 / d)
        gs = g / d
        Z = prob.gauge(st) * d[:, None]
        # suppress steps along the scale ambiguities (g @ Z = 0 for modal damping) with a
        # penalty 1e3 Z Z^T, applied by the Woodbury identity to keep the arrow structure
        Z *= np.sqrt(1e3) / np.maximum(np.linalg.norm(Z, axis=0), 1e-300)
        p_eff = prob.n_par - Z.shape[1]
        floor = step_tol ** 2 * p_eff * cost / max(n_res - p_eff, 1)
        accepted = False
        for k in range(30):
            try:
                step, pred = _lm_step(A, gs, Z, lam_lm, prob)
                if k == 0 and pred <= floor:
                    # a damped step underestimates the Gauss-Newton step: check the step
                    # with the damping _UNRESOLVED (the predicted decrease falls with the
                    # damping, so a smaller lambda already bounds it)
                    converged = lam_lm <= unresolved or \
                        _lm_step(A, gs, Z, unresolved, prob)[1] <= floor
                    if converged:
                        break   # at the noise floor: the negligible step need not be taken
            except np.linalg.LinAlgError:
                lam_lm *= nu_lm
                nu_lm *= 2
                continue
            dx = step / d
            trial = prob.unpack(x + dx, st)
            _balance(trial)     # retraction onto the balanced scaling (cost-neutral if modal)
            ok = np.all(trial.wf > 0) and np.all(np.isfinite(dx))
            if ok and prob.n_pm:
                ok = bool(np.all(trial.pm[:, 0] > prob.w[-1]) and np.all(trial.pm[:, 1] >= 0))
            if ok and prob.viscous:
                ok = np.linalg.eigvalsh(trial.Dm).min() >= 0
            elif ok:
                ok = np.all(np.diag(trial.Dm) >= 0)
            r_new, c_new = prob.residual(trial) if ok else (None, np.inf)
            rho = (cost - c_new) / pred if pred > 0 else -1.0
            if ok and c_new < cost:
                accepted = True
                # Nielsen's update, but a tenth (Marquardt's factor) when the quadratic
                # model predicted well: weakly determined directions (the upper-residual
                # pseudo-modes) then converge without a damping-limited crawl
                lam_lm *= (0.1 if rho > 0.5 else max(1 / 3, 1 - (2 * rho - 1) ** 3)) \
                    if rho > 0 else 1.0
                nu_lm = 2.0
                break
            lam_lm *= nu_lm
            nu_lm *= 2
        if not accepted:
            converged = True  # at the noise floor, or no decrease possible: a local minimum
            break
        rel = (cost - c_new) / max(cost, 1e-300)
        st = trial
        x = prob.pack(st)
        if rel < 1e-14:
            cost = c_new
            converged = True
            break
        JTJ, g, cost = prob.normal_equations(st, r_new)
    return st, it, converged, cost


# ------------------------------------------------------------------------------ main
def fit_modal(
    frf: FrequencyResponse,
    *,
    n_flex: int,
    n_rigid: int = 3,
    damping: str = "modal",
    rigid_shapes: str = "affine",
    weights: str = "relative",
    freq_range: tuple[float, float] | None = None,
    init: ModalModel | Mapping[str, Any] | None = None,
    center: Any = None,
    residual: str = "pseudo-mode",
    n_upper: int = 2,
    max_iter: int = 60,
) -> ModalFit:
    """Fit the modal model of paper eqs. (2), (4) to a measured MIMO FRF.

    Estimates ``Omega^2``, ``D_m``, ``R`` and ``L_hat`` of
    ``H(omega_k) = L_hat (Omega^2 - omega_k^2 I + j omega_k D_m)^{-1} R`` (plus an
    optional upper residual) by structured weighted least squares: start values
    from CMIF peaks and an LSFD fit, then Levenberg-Marquardt on all parameters
    with the output-local ones (``L_hat`` rows, residual rows) eliminated as in
    variable projection (Golub & Pereyra 1973), first on the lines that carry the
    pole information, then on all lines until the noise floor. See the module docstring for the
    algorithm and the normalisation of the modes.

    Parameters
    ----------
    frf : FrequencyResponse
        Measured FRF ``(n_freq, n_out, n_in)``.
    n_flex : int
        Number of flexible modes to fit (>= 0); the band must show at least that
        many resonances (unless ``init`` is given).
    n_rigid : int
        Number of rigid-body modes (``omega = 0``, response ``-1/omega^2``). With
        ``rigid_shapes="affine"``: 3 (heave, tilt about y, tilt about x) or 1
        (heave only).
    damping : {"modal", "viscous"}
        ``"modal"``: ``D_m = diag(2 zeta_i omega_i)``. ``"viscous"``: full symmetric
        ``D_m`` on the flexible block (rigid rows/columns zero), started from the
        modal fit.
    rigid_shapes : {"affine", "free"}
        ``"affine"``: rigid shapes fixed to ``1, x - x_c, y - y_c`` on
        ``frf.output_xy`` (only their ``R`` rows are estimated). ``"free"``: rigid
        shapes estimated too (normalised by an SVD of the rigid residue).
    weights : {"relative", "variance", "none"}
        Per-entry weights: ``1/|H|``, ``1/sqrt(variance)`` or none. Unweighted
        residuals do not whiten FRF noise, so the noise-floor stopping rule then asks
        for a remaining step 1000 times shorter and every line is used throughout.
    freq_range : (float, float), optional
        Band in Hz to fit (default: all lines).
    init : ModalModel or dict, optional
        Start values of the flexible poles, a ModalModel or
        ``{"omega": rad/s, "zeta": ...}`` with ``n_flex`` entries.
    center : array_like (2,), optional
        Reference point of the affine rigid shapes (default: centre of the bounding
        box of ``frf.output_xy``).
    residual : {"pseudo-mode", "constant", "none"}
        Upper residual fitted alongside, not part of the returned model (see the
        module docstring): ``"pseudo-mode"`` = real constant per channel plus
        ``n_upper`` damped pseudo-modes above the band with full-rank residues;
        ``"constant"`` = the constant only; ``"none"``.
    n_upper : int
        Number of pseudo-modes for ``residual="pseudo-mode"`` (default 2). In the
        viscous stage their poles are kept from the modal stage.
    max_iter : int
        Cap on Levenberg-Marquardt iterations per stage (line subset, all lines and,
        for ``damping="viscous"``, the viscous stage).

    Returns
    -------
    ModalFit

    Raises
    ------
    InputError
        On bad arguments or data (named in the message), e.g. non-finite ``H``,
        ``freq_range`` outside the data, fewer resonances than ``n_flex``,
        missing ``output_xy`` for affine rigid shapes.

    Warns
    -----
    RuntimeWarning
        If the iteration did not reach the noise floor within ``max_iter`` iterations
        (with a hint on what to try).
    """
    if not isinstance(frf, FrequencyResponse):
        raise fail("frf", "a FrequencyResponse", type(frf).__name__)
    freq_all = as_array("frf.freq", frf.freq, ndim=1)
    H_all = as_array("frf.H", frf.H, ndim=3, complex_ok=True)
    if H_all.shape[0] != freq_all.size:
        raise fail("frf.H", f"{freq_all.size} frequency slices", H_all.shape[0])
    if not isinstance(n_flex, (int, np.integer)) or isinstance(n_flex, bool) or n_flex < 0:
        raise fail("n_flex", "a non-negative integer", repr(n_flex))
    if not isinstance(n_rigid, (int, np.integer)) or isinstance(n_rigid, bool) or n_rigid < 0:
        raise fail("n_rigid", "a non-negative integer", repr(n_rigid))
    nf, nr = int(n_flex), int(n_rigid)
    for name, val, allowed in (("damping", damping, _DAMPING), ("weights", weights, _WEIGHTS),
                               ("rigid_shapes", rigid_shapes, _RIGID),
                               ("residual", residual, _RESIDUAL)):
        if not isinstance(val, str) or val not in allowed:
            raise fail(name, "one of " + ", ".join(repr(a) for a in allowed), repr(val))
    if not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise fail("max_iter", "a positive integer", repr(max_iter))
    n_pm = 0
    if residual == "pseudo-mode":
        if not isinstance(n_upper, (int, np.integer)) or isinstance(n_upper, bool) \
                or n_upper < 1:
            raise fail("n_upper", "a positive integer", repr(n_upper))
        n_pm = int(n_upper)
    if nf + nr == 0:
        raise fail("n_flex", "at least one mode (n_flex + n_rigid >= 1)", 0)
    affine = rigid_shapes == "affine"
    ctr = None
    if affine and nr:
        if nr not in (1, 3):
            raise fail("n_rigid", "3 (heave and two tilts) or 1 (heave) for affine rigid shapes",
                       nr)
        if frf.output_xy is None:
            raise fail("frf.output_xy", "sensor coordinates for rigid_shapes='affine'", "None")
        xy = as_array("frf.output_xy", frf.output_xy, shape=(H_all.shape[1], 2))
        ctr = (0.5 * (xy.min(0) + xy.max(0)) if center is None
               else as_array("center", center, shape=(2,)))
        _check_rigid_resolvable(xy, nr, ctr)
    # band
    if freq_range is None:
        sel = np.arange(freq_all.size)
    else:
        fr = as_array("freq_range", freq_range, shape=(2,))
        if not fr[0] < fr[1] or fr[1] < freq_all[0] or fr[0] > freq_all[-1]:
            raise fail("freq_range", f"(low, high) with low < high overlapping the data "
                       f"[{freq_all[0]:.6g}, {freq_all[-1]:.6g}] Hz", fr.tolist())
        if fr[0] < freq_all[0] * (1 - 1e-12) or fr[1] > freq_all[-1] * (1 + 1e-12):
            raise fail("freq_range", f"a band inside the data [{freq_all[0]:.6g}, "
                       f"{freq_all[-1]:.6g}] Hz", fr.tolist())
        sel = np.flatnonzero((freq_all >= fr[0]) & (freq_all <= fr[1]))
    ny, nu = H_all.shape[1], H_all.shape[2]
    n_unknown_per_out = (nf + (nr if not affine else 0)
                         + (nu * (1 + n_pm) if residual != "none" else 0))
    if sel.size * nu < n_unknown_per_out + 2 * nf or sel.size < 2 * nf + 2:
        raise fail("freq_range", f"enough lines for {nf} flexible modes", f"{sel.size} lines")
    freq = freq_all[sel]
    H = H_all[sel]
    if not np.all(np.abs(H) > 0) and weights == "relative":
        raise fail("frf.H", "nonzero entries for weights='relative'",
                   f"{int(np.sum(np.abs(H) == 0))} zero entries")
    W2 = _weights(frf, H, sel, weights)

    prob = _Problem(freq, H, W2, nr, nf, viscous=False, free_rigid=not affine and nr > 0,
                    use_res=residual != "none", n_pm=n_pm)
    Lr0 = _rigid_shapes(as_array("frf.output_xy", frf.output_xy), nr, ctr) if affine and nr \
        else np.zeros((ny, nr))
    # ---- start values
    if nf == 0:
        wf0, z0 = np.zeros(0), np.zeros(0)
    elif init is None:
        wf0, z0 = _find_poles(freq, H, nf)
    else:
        wf0, z0 = _init_from(init, nf)
    w_top = prob.w[-1]
    wu0 = w_top * (1.05 + 0.1 * np.arange(n_pm))
    pm0 = np.column_stack([wu0, 2 * 0.01 * wu0]).reshape(n_pm, 2)
    st = _lsfd(prob, wf0, z0, Lr0, free_rigid=prob.free_rigid, pm=pm0)
    # The noise-floor rule estimates one noise variance from the weighted residual, valid
    # when the weights whiten the noise ("variance"; "relative" for noise proportional to
    # |H|). Unweighted residuals are dominated by the noise of the large low-frequency
    # response while the resonances are measured far more precisely: their statistical
    # error would be overstated, so the step must be far shorter, and the full
    # Gauss-Newton step counts. Their sum is also dominated by the lowest lines, where
    # the 1/omega^2 response varies fastest relative to itself: no line subset stands
    # for it.
    unweighted = weights == "none"
    tol, unres = (_STEP_TOL_UNWEIGHTED, 0.0) if unweighted else (_STEP_TOL, _UNRESOLVED)
    coarse = None if unweighted else \
        _informative_lines(freq, wf0, z0, w_upper=wu0.min() if n_pm else None)
    if coarse is not None:
        # approach the minimum on the lines that carry the pole information (and a
        # quadrature-weighted sample of the rest), then finish on all lines
        idx, mult = coarse
        sub = _Problem(freq[idx], H[idx], W2[idx] * mult[:, None, None], nr, nf,
                       viscous=False, free_rigid=prob.free_rigid, use_res=prob.use_res,
                       n_pm=n_pm)
        # its minimum lies about one statistical error (step_tol = 1) from the full one:
        # iterating it more precisely than that would be wasted; but its steps are cheap,
        # so it follows the weakly determined directions too (unresolved = 0: the full
        # Gauss-Newton step), where the iteration is slow and nonlinear
        st = _levenberg_marquardt(sub, st, max_iter, step_tol=10 * tol, unresolved=0.0)[0]
    st, iters, conv, cost = _levenberg_marquardt(prob, st, max_iter, step_tol=tol,
                                                 unresolved=unres)
    if damping == "viscous" and nf:
        prob = _Problem(freq, H, W2, nr, nf, viscous=True, free_rigid=prob.free_rigid,
                        use_res=prob.use_res, n_pm=n_pm, free_pm=False)
        st, iters, conv, cost = _levenberg_marquardt(prob, st, max_iter, step_tol=tol)
    if not conv:
        warnings.warn(f"fit_modal: Levenberg-Marquardt did not converge in {max_iter} "
                      "iterations; try a larger max_iter, a narrower freq_range around the "
                      "resonances, or start values via init=", RuntimeWarning, stacklevel=2)
    return _finish(prob, st, frf, iters, conv, cost, ctr, weights, sel, affine)


def _mode_energies(prob: _Problem, st: _State, r: np.ndarray,
                   Hfit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per mode ``i``: ``sum W2 |t_i|^2`` and ``sum W2 |r + t_i|^2`` of its FRF term ``t_i``.

    Rigid modes and modally damped flexible ones contribute rank-one terms
    ``t_i = g_i(omega) l_i r_i^T`` (``g_i = -1/omega^2`` or
    ``1/(omega_i^2 - omega^2 + j omega d_i)``), so both sums reduce to weighted
    products with ``l_i`` and ``r_i`` without forming ``t_i``:
    ``sum W2 |t_i|^2 = sum_k |g_i|^2 (l_i^2)^T W2_k (r_i^2)`` and
    ``sum W2 |r + t_i|^2 = sum W2 |r|^2 + 2 Re sum_k g_i l_i^T (W2 conj(r))_k r_i
    + sum W2 |t_i|^2``. With coupled (viscous) damping a mode also shapes the others'
    response and its term is the difference of two model evaluations.
    """
    nr, nf = prob.nr, prob.nf
    W2, w = prob.W2, prob.w
    nk, ny, nu = W2.shape
    err = float(np.sum(W2 * (r.real ** 2 + r.imag ** 2)))
    if prob.viscous:
        en, err_wo = np.zeros(nr + nf), np.zeros(nr + nf)
        for i in range(nr + nf):
            s2 = st.copy()
            s2.R[i] = 0.0
            if i >= nr:
                s2.Lf[:, i - nr] = 0.0
            t = Hfit - prob.predict(s2)
            en[i] = np.sum(W2 * np.abs(t) ** 2)
            err_wo[i] = np.sum(W2 * np.abs(r + t) ** 2)
        return en, err_wo
    L = np.hstack([st.Lr, st.Lf])                                   # (ny, n_modes)
    G = np.column_stack([np.repeat((-1.0 / w ** 2)[:, None], nr, axis=1) + 0j,
                         1.0 / (st.wf[None, :] ** 2 - w[:, None] ** 2
                                + 1j * w[:, None] * np.diag(st.Dm)[None, :])])
    Y = (W2.reshape(nk * ny, nu) @ (st.R ** 2).T).reshape(nk, ny, -1)
    en = np.sum(np.abs(G) ** 2 * np.sum(Y * (L ** 2)[None], axis=1), axis=0)
    X = ((W2 * r).reshape(nk * ny, nu) @ st.R.T.astype(complex)).reshape(nk, ny, -1)
    cross = np.real(np.sum(G * np.conj(np.einsum("koi,oi->ki", X, L)), axis=0))
    return en, err + 2 * cross + en


def _normalise(prob: _Problem, st: _State, affine: bool) -> _State:
    st = st.copy()
    nf, nr = prob.nf, prob.nr
    order = np.argsort(st.wf)
    st.wf = st.wf[order]
    st.Dm = st.Dm[np.ix_(order, order)]
    st.Lf = st.Lf[:, order]
    st.R = np.vstack([st.R[:nr], st.R[nr:][order]])
    if prob.viscous:
        scale = np.ones(nf)     # balanced modes (see _balance): only signs are chosen
    else:
        scale = np.abs(st.Lf).max(0) if nf else np.zeros(0)
    for i in range(nf):
        k = np.argmax(np.abs(st.Lf[:, i]))
        sgn = 1.0 if st.Lf[k, i] >= 0 else -1.0
        s = sgn * scale[i]
        st.Lf[:, i] /= s
        st.R[nr + i] *= s
        if prob.viscous:
            st.Dm[i, :] *= sgn
            st.Dm[:, i] *= sgn
    if nr and not affine:
        A = st.Lr @ st.R[:nr]
        U, S, Vt = np.linalg.svd(A, full_matrices=False)
        Lr, Rr = U[:, :nr].copy(), S[:nr, None] * Vt[:nr]
        for i in range(nr):
            k = np.argmax(np.abs(Lr[:, i]))
            if Lr[k, i] < 0:
                Lr[:, i] *= -1
                Rr[i] *= -1
        st.Lr, st.R = Lr, np.vstack([Rr, st.R[nr:]])
    return st


def _finish(prob: _Problem, st: _State, frf: FrequencyResponse, iters: int, conv: bool,
            cost: float, ctr, weights: str, sel: np.ndarray, affine: bool) -> ModalFit:
    st = _normalise(prob, st, affine)
    nf, nr = prob.nf, prob.nr
    vals = [st.wf, st.Dm, st.R, st.Lf, st.Lr, st.Dres, st.pm, st.Au]
    if not all(np.all(np.isfinite(v)) for v in vals):
        raise SolverError("fit_modal: the fit produced non-finite parameters; try init=, "
                          "a narrower freq_range or weights='variance'")
    omega = np.concatenate([np.zeros(nr), st.wf])
    L = np.hstack([st.Lr, st.Lf])
    kw: dict[str, Any] = dict(n_rigid=nr, sensor_xy=frf.output_xy, actuator_xy=frf.input_xy)
    if prob.viscous:
        D = np.zeros((nr + nf, nr + nf))
        D[nr:, nr:] = st.Dm
        model = ModalModel(omega, st.R, L, D_m=D, **kw)
        zeta_f = np.diag(st.Dm) / (2 * st.wf)
    else:
        zeta_f = np.diag(st.Dm) / (2 * st.wf) if nf else np.zeros(0)
        model = ModalModel(omega, st.R, L, zeta=np.concatenate([np.zeros(nr), zeta_f]), **kw)
    Hfit = prob.predict(st)
    r = prob.H - Hfit
    W2 = prob.W2
    rv = r.view(float).reshape(*r.shape, 2)
    r2 = np.einsum("koux,koux->kou", rv, rv)
    err_ch = np.einsum("kou,kou->ou", W2, r2)
    Hv = np.ascontiguousarray(prob.H).view(float).reshape(*r.shape, 2)
    ref_ch = np.einsum("kou,koux,koux->ou", W2, Hv, Hv)
    ref_sum = float(ref_ch.sum())
    error = float(np.sqrt(err_ch.sum() / ref_sum))
    ch_err = np.sqrt(err_ch / ref_ch)
    noise_ratio = None
    if frf.variance is not None:
        v = np.asarray(frf.variance)
        v = v if sel.size == v.shape[0] else v[sel]
        pos = v > 0
        if np.all(pos):
            noise_ratio = float(np.sqrt(np.mean(r2 / v)))
        elif np.any(pos):
            noise_ratio = float(np.sqrt(np.mean(r2[pos] / v[pos])))
    # per-mode table: remove one mode's term
    rows = []
    en, err_wo = _mode_energies(prob, st, r, Hfit)
    en_share = en / en.sum() if en.sum() > 0 else en
    for i in range(nr + nf):
        e_wo = float(np.sqrt(err_wo[i] / ref_sum))
        rig = i < nr
        rows.append(ModeFit(mode=i, kind="rigid" if rig else "flexible",
                            freq_hz=0.0 if rig else float(st.wf[i - nr] / (2 * np.pi)),
                            zeta=0.0 if rig else float(zeta_f[i - nr]),
                            error_without=e_wo, contribution=e_wo - error,
                            energy=float(en_share[i])))
    weak = [r.mode for r in rows if r.kind == "flexible" and r.contribution < 0.05 * error]
    if weak:
        warnings.warn(f"fit_modal: flexible mode(s) {weak} barely improve the fit "
                      "(dropping one raises the error by < 5 %): possibly spurious; try a "
                      "smaller n_flex, a different freq_range or init=", RuntimeWarning,
                      stacklevel=3)
    res = readonly(st.Dres.copy()) if prob.use_res else None
    upm = np.column_stack([st.pm[:, 0] / (2 * np.pi), st.pm[:, 1] / (2 * st.pm[:, 0])]) \
        if prob.n_pm else np.zeros((0, 2))
    return ModalFit(model=model, modes=tuple(rows), error=error,
                    channel_error=readonly(ch_err), noise_ratio=noise_ratio,
                    iterations=int(iters), converged=bool(conv), residual=res,
                    freq=readonly(prob.freq.copy()), weights=weights,
                    center=None if ctr is None else readonly(np.asarray(ctr, float).copy()),
                    cost=float(cost), upper_modes=readonly(upm),
                    upper_residues=readonly(st.Au[:prob.n_pm].copy()))

