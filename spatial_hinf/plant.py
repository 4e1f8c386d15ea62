"""Generalized plants for preview feedforward design (paper Sec. 4.2, eq. 9).

Building blocks, each exact (no approximation is introduced anywhere):

* :func:`design_model` -- the ZOH model ``G_eta`` of eq. (2) with modal outputs,
  optionally with its sampling zeros cancelled per mode (docs "How hinfsyn works", trap 2);
* :func:`coprime_factors` -- ``G_eta = N M^{-1}`` from a stabilising state feedback
  (trap 1), so that ``K = M Q`` with ``Q`` stable parametrises every stable ``K``
  with ``G_eta K`` stable;
* weights: :func:`lowpass2` (the paper's ``f_1``) and :func:`reference_weight`
  (low-frequency boosted, trap 4);
* :func:`preview_plant` -- the standard plant of eq. (9) with the ``Lt`` in ``P12``
  that Lemma 1 requires (the paper prints ``-W_e G_eta``; DESIGN.md section 7).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg

from ._validate import as_array, check_positive, fail
from .lti import lft as _lft
from .lti import make_ss, spectral_bound, ss_data
from .modal import ModalModel

__all__ = [
    "GeneralizedPlant",
    "coprime_factors",
    "delay",
    "design_model",
    "lowpass2",
    "reference_weight",
    "preview_plant",
    "relative_degree",
    "tracking_plant",
    "tf_ss",
]


@dataclass(frozen=True)
class GeneralizedPlant:
    """A standard plant with its w/u/z/y partition (paper Fig. 7, eq. 9).

    ::

                 +-----------+
        w ------>|           |------> z   (weighted spatial error e~)
                 |     P     |
        u ------>|           |------> y   (what the controller sees)
                 +-----------+
                   ^       |
                   |   K   |          u = K y   (closed loop F_l(P, K))
                   +-------+

    Parameters
    ----------
    sys : control.StateSpace
        The plant, inputs ``[w; u]``, outputs ``[z; y]``.
    nmeas : int
        Number of measurements ``y`` (last outputs).
    ncon : int
        Number of controls ``u`` (last inputs).
    info : dict
        Free-form description of how the plant was built (for reports).

    Raises
    ------
    InputError
        If the partition does not fit the system.
    """

    sys: control.StateSpace
    nmeas: int
    ncon: int
    info: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.sys, control.StateSpace):
            raise fail("sys", "a control.StateSpace", type(self.sys).__name__)
        if not 1 <= self.nmeas < self.sys.noutputs or not 1 <= self.ncon < self.sys.ninputs:
            raise fail("nmeas/ncon", f"1 <= nmeas < {self.sys.noutputs} and "
                       f"1 <= ncon < {self.sys.ninputs}", (self.nmeas, self.ncon))

    @property
    def n_w(self) -> int:
        """Number of exogenous inputs ``w``."""
        return self.sys.ninputs - self.ncon

    @property
    def n_z(self) -> int:
        """Number of performance outputs ``z``."""
        return self.sys.noutputs - self.nmeas

    def lft(self, K: control.StateSpace | np.ndarray) -> control.StateSpace:
        """Close the loop ``u = K y``: the lower LFT ``F_l(P, K)`` from ``w`` to ``z``.

        Parameters
        ----------
        K : control.StateSpace or array_like
            Controller (``nmeas`` inputs, ``ncon`` outputs).

        Returns
        -------
        control.StateSpace
        """
        return _lft(self.sys, K, self.nmeas, self.ncon)


# ---------------------------------------------------------------------- weights
def tf_ss(num: Any, den: Any) -> control.StateSpace:
    """SISO transfer function to state space by :func:`scipy.signal.tf2ss`.

    One fixed realisation (controller canonical form) whatever python-control's
    own conversion does -- it switches to slycot's TD04AD when slycot is
    installed, and the H-infinity computations on the 10 kHz preview plant are
    sensitive enough to the realisation to give different answers (measured:
    a certificate failure without slycot that passed with it). Weights of paper
    eq. (8).

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients, highest power first.

    Returns
    -------
    control.StateSpace
    """
    import scipy.signal

    a, b, c, d = scipy.signal.tf2ss(np.atleast_1d(num), np.atleast_1d(den))
    return control.ss(a, b, c, d)


def lowpass2(fc: float = 1000.0, damping: float = np.sqrt(0.5)) -> control.StateSpace:
    """Second-order low-pass ``w_c^2 / (s^2 + 2 d w_c s + w_c^2)`` (the paper's ``f_1``).

    Parameters
    ----------
    fc : float
        Cut-off frequency in Hz (paper Sec. 5.2: 1 kHz).
    damping : float
        Damping ratio (default Butterworth, 1/sqrt(2)).

    Returns
    -------
    control.StateSpace
        Continuous-time SISO filter with DC gain 1.

    Raises
    ------
    InputError
        If ``fc`` or ``damping`` is not positive.
    """
    wc = 2 * np.pi * check_positive("fc", fc)
    d = check_positive("damping", damping)
    return tf_ss([wc ** 2], [1.0, 2 * d * wc, wc ** 2])


def reference_weight(fc: float = 1000.0, f_boost: float = 300.0, f_low: float = 0.3,
                     order: int = 2) -> control.StateSpace:
    """Low-frequency boosted reference weight ``f_1(s) ((s + w_b)/(s + w_l))^order``.

    docs "How hinfsyn works", trap 4: the literal ``f_1`` leaves low frequencies
    unconstrained; shaping ``W_r0`` like the reference spectrum (paper Sec. 4.2,
    below eq. 8) with a DC gain of ``(f_boost / f_low)^order`` (1e6 by default)
    forces accurate low-frequency tracking.

    Parameters
    ----------
    fc : float
        Cut-off of the 2nd-order low-pass in Hz.
    f_boost, f_low : float
        Zero and pole frequencies of the boost (Hz), ``f_low < f_boost``.
    order : int
        Number of boost sections.

    Returns
    -------
    control.StateSpace
        Continuous-time SISO weight.

    Raises
    ------
    InputError
        If ``f_low >= f_boost`` or a frequency is not positive.
    """
    fb, fl = check_positive("f_boost", f_boost), check_positive("f_low", f_low)
    if fl >= fb:
        raise fail("f_low", f"a frequency below f_boost = {fb} Hz", fl)
    wc = 2 * np.pi * check_positive("fc", fc)
    num, den = np.array([wc ** 2]), np.array([1.0, np.sqrt(2.0) * wc, wc ** 2])
    for _ in range(int(order)):
        num = np.polymul(num, [1.0, 2 * np.pi * fb])
        den = np.polymul(den, [1.0, 2 * np.pi * fl])
    return tf_ss(num, den)


def discrete_weight(name: str, W: Any, Ts: float, siso: bool) -> control.StateSpace:
    """Validate a weight (stable; SISO if asked) and return it discrete (ZOH) at ``Ts``."""
    if isinstance(W, control.TransferFunction):
        W = control.ss(W)
    if not isinstance(W, control.StateSpace):
        raise fail(name, "a control.StateSpace or TransferFunction filter", type(W).__name__)
    if siso and (W.ninputs != 1 or W.noutputs != 1):
        raise fail(name, "a SISO filter", f"{W.noutputs}x{W.ninputs}")
    a, b, c, d = ss_data(W)
    for part, m in zip("ABCD", (a, b, c, d), strict=True):
        as_array(f"{name}.{part}", m)
    if W.isdtime(strict=True):
        if not np.isclose(float(W.dt), Ts, rtol=1e-12):
            raise fail(f"{name}.dt", f"the design sample time {Ts}", W.dt)
        if spectral_bound(a, True) >= 1:
            raise fail(name, "a stable filter", "a pole on or outside the unit circle")
        return W
    if a.size and np.max(np.linalg.eigvals(a).real) >= 0:
        raise fail(name, "a stable filter", "a pole in the closed right half plane")
    return control.sample_system(W, Ts, method="zoh")


def delay(tau: int, n: int, Ts: float) -> control.StateSpace:
    """Pure delay ``z^{-tau} I_n`` as a shift register: the preview of paper eq. (9).

    Parameters
    ----------
    tau : int
        Delay in samples (>= 0).
    n : int
        Number of channels.
    Ts : float
        Sample time.

    Returns
    -------
    control.StateSpace
    """
    if tau == 0:
        return make_ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), np.eye(n), Ts)
    A = np.kron(np.eye(tau, k=-1), np.eye(n))
    B = np.zeros((tau * n, n))
    B[:n] = np.eye(n)
    C = np.zeros((n, tau * n))
    C[:, -n:] = np.eye(n)
    return make_ss(A, B, C, np.zeros((n, n)), Ts)


# ----------------------------------------------------------------- design model
def design_model(model: ModalModel, Ts: float, *,
                 cancel_sampling_zeros: bool = True) -> control.StateSpace:
    """ZOH model ``G_eta`` (inputs ``u``, outputs ``eta``) of eq. (2), paper Sec. 4.1.

    With ``cancel_sampling_zeros`` every mode's ZOH transfer
    ``(b_1 z + b_0) / (z^2 + a_1 z + a_0)`` is replaced by ``(b_1 + b_0) z / (...)``:
    the sampling zero near ``z = -1`` is removed with DC gain and relative degree
    kept (docs "How hinfsyn works", trap 2). Only the output rows change; the state
    matrices stay the exact ZOH ones, so ``M`` of :func:`coprime_factors` is an
    exact copy of the design model's dynamics (trap 6). The cancelled model leads
    the true ZOH response by half a sample (trap 5).

    Parameters
    ----------
    model : ModalModel
        Continuous-time modal model (modal damping when cancelling zeros).
    Ts : float
        Sample time in seconds; every mode must lie below Nyquist.
    cancel_sampling_zeros : bool
        Cancel the sampling zeros per mode.

    Returns
    -------
    control.StateSpace
        Discrete system with state ``[eta; eta']`` and output ``eta``.

    Raises
    ------
    InputError
        If a mode is above the Nyquist frequency, or zeros are to be cancelled
        in a model with non-diagonal damping.
    """
    Ts = check_positive("Ts", Ts)
    if model.freq_hz.max() >= 0.5 / Ts:
        raise fail("Ts", f"a sample time with every mode below Nyquist (max mode "
                   f"{model.freq_hz.max():.1f} Hz)", f"Ts = {Ts} (Nyquist {0.5 / Ts:.1f} Hz)")
    G = model.discretize(Ts, outputs="modal")
    if not cancel_sampling_zeros:
        return G
    Dm = model.damping_matrix
    if np.any(Dm != np.diag(np.diag(Dm))):
        raise fail("cancel_sampling_zeros", "a modally damped model (per-mode zeros)",
                   "a full damping matrix D_m; pass cancel_sampling_zeros=False")
    n = model.n_modes
    A, B = G.A, G.B
    C = np.zeros((n, 2 * n))
    for i in range(n):
        idx = [i, n + i]
        A2 = A[np.ix_(idx, idx)]
        # direction of the modal force in this mode's 2-state block
        b = B[idx] @ np.linalg.pinv(model.R[i:i + 1]) if np.any(model.R[i]) else None
        if b is None:
            C[i, i] = 1.0
            continue
        b = b.ravel()
        v0 = np.array([-A2[1, 1] * b[0] + A2[0, 1] * b[1], A2[1, 0] * b[0] - A2[0, 0] * b[1]])
        n1, n0 = b[0], v0[0]  # numerator of eta_i / v:  n1 z + n0
        C[i, idx] = np.linalg.solve(np.vstack([b, v0]), [n1 + n0, 0.0])
    return make_ss(A, B, C, np.zeros((n, model.n_inputs)), Ts)


def rigid_feedback(model: ModalModel, G: control.StateSpace,
                    bandwidth_hz: float = 30.0) -> np.ndarray:
    """Stabilising state feedback acting on the rigid-body states only.

    Decouples the rigid modes through ``R_rig^+`` and places each at
    ``bandwidth_hz`` by discrete LQR on a unit double integrator.
    """
    n, nr, Ts = model.n_modes, model.n_rigid, float(G.dt)
    F = np.zeros((model.n_inputs, 2 * n))
    if nr == 0:
        return F
    Rr = model.R[:nr]
    if np.linalg.matrix_rank(Rr) < nr:
        raise fail("model.R", f"rigid-body input rows of full rank {nr} (each rigid mode "
                   "actuated)", f"rank {np.linalg.matrix_rank(Rr)}")
    wc = 2 * np.pi * bandwidth_hz
    Ai = np.array([[1.0, Ts], [0.0, 1.0]])
    Bi = np.array([[Ts ** 2 / 2], [Ts]])
    Q = np.diag([wc ** 4, 0.0])
    X = scipy.linalg.solve_discrete_are(Ai, Bi, Q, np.eye(1))
    f = -np.linalg.solve(Bi.T @ X @ Bi + 1.0, Bi.T @ X @ Ai)  # (1, 2)
    Fv = np.zeros((nr, 2 * n))
    for i in range(nr):
        Fv[i, i], Fv[i, n + i] = f[0, 0], f[0, 1]
    return np.linalg.pinv(Rr) @ Fv


def coprime_factors(G: control.StateSpace, F: np.ndarray) -> tuple[control.StateSpace, ...]:
    """Right coprime factors ``G = N M^{-1}`` from a stabilising state feedback ``F``.

    Zhou, Doyle & Glover (1996), Sec. 5.4; docs "How hinfsyn works", trap 1.

    ``M = (A + B F, B, F, I)`` and ``N = (A + B F, B, C, D + ...)`` (DESIGN.md
    section 7, trap 1). By the Bezout identity ``{K stable : G K stable} =
    {M Q : Q stable}``, so designing ``Q`` against ``N`` is exact.

    Parameters
    ----------
    G : control.StateSpace
        Discrete system (e.g. :func:`design_model`).
    F : array_like, shape (n_u, n_x)
        State feedback with ``A + B F`` stable.

    Returns
    -------
    N, M : control.StateSpace

    Raises
    ------
    InputError
        If ``F`` has the wrong shape or does not stabilise.
    """
    A, B, C, D = ss_data(G)
    F = as_array("F", F, shape=(B.shape[1], A.shape[0]))
    AF = A + B @ F
    rho = spectral_bound(AF, True)
    if rho >= 1.0:
        raise fail("F", "a stabilising state feedback (spectral radius of A + B F < 1)",
                   f"spectral radius {rho:.6f}")
    N = make_ss(AF, B, C + D @ F, D, G.dt)
    M = make_ss(AF, B, F, np.eye(B.shape[1]), G.dt)
    return N, M


def _blocks(*systems: control.StateSpace, dt: float) -> tuple[np.ndarray, ...]:
    """Block-diagonal stacking of the states of several systems (helper)."""
    mats = [ss_data(s) for s in systems]
    A = scipy.linalg.block_diag(*[m[0] for m in mats])
    return A, [m[1] for m in mats], [m[2] for m in mats], [m[3] for m in mats]


def tracking_plant(N: control.StateSpace, C_perf: np.ndarray, E_ref: np.ndarray, *,
                   W_f: control.StateSpace, W_e: np.ndarray | control.StateSpace,
                   tau: int, commute: bool = True,
                   W_u: control.StateSpace | None = None) -> GeneralizedPlant:
    """Preview tracking plant ``z = W_e (E_ref z^-tau W w - C_perf N u)``.

    With ``commute`` (``W_f`` SISO, applied to every reference channel) the weight
    is moved off the measurement (docs "How hinfsyn works", trap 8):
    ``z = W_e (E_ref z^-tau W_f w - C_perf N (W_f I) u)``, ``y = w``, which has the
    same closed loop ``W_e (E_ref z^-tau - C_perf N Q) W_f`` for every ``Q``
    and makes the problem a disturbance-feedforward one (``D21 = I``). Otherwise
    the literal eq. (9): ``y = W_f w``.

    Parameters
    ----------
    N : control.StateSpace
        Stable numerator factor (``n_m`` outputs, ``n_u`` inputs).
    C_perf : array_like, shape (n_p, n_m)
        Performance map (``Lt`` for the global design, ``L(rho_bar)`` for local).
    E_ref : array_like, shape (n_p, n_w)
        How the reference enters the performance output.
    W_f : control.StateSpace
        Discrete, stable reference weight (SISO; diagonal via ``commute=False``).
    W_e : array_like or control.StateSpace
        Output weight, constant ``(n_e, n_p)`` or a stable discrete filter.
    tau : int
        Preview in samples (>= 0). The control path (relative degree ``r``) is
        advanced by ``k = min(tau, r)`` samples and the reference delayed by
        ``tau - k`` (exact: the closed loop is multiplied by the all-pass ``z^k``).
        For ``tau >= r``, ``D12`` is the leading Markov parameter ``C A^(r-1) B``
        (full rank, a regular problem, docs "How hinfsyn works", trap 3); for
        ``tau < r`` (less preview than the plant's delay, paper Sec. 5.2 uses
        ``tau = 5 >= r = 2``) the problem is singular, ``D12 = 0`` (to rounding),
        but well posed.
    commute : bool
        Use the commuted (disturbance-feedforward) form.
    W_u : control.StateSpace, optional
        Commuted form only: the SISO filter on the control path (default ``W_f``).
        With ``W_f = W_u b``, ``b`` biproper and minimum phase, the closed loop is
        ``W_e (E_ref z^-tau W_f - C_perf N W_u Q')`` and ``Q = b^{-1} Q'`` is the
        controller: exact, and it keeps a slow low-frequency boost ``b`` out of the
        control path, where its poles near ``z = 1`` ruin the Riccati conditioning.

    Returns
    -------
    GeneralizedPlant
        ``info`` holds ``tau``, ``commuted``, ``advance`` (``k``) and
        ``relative_degree`` (``r``).

    Raises
    ------
    InputError
        If ``tau`` is not a non-negative integer, or no Markov parameter of the
        control path has full rank (:func:`relative_degree`).
    """
    if not isinstance(tau, (int, np.integer)) or isinstance(tau, bool) or tau < 0:
        raise fail("tau", "a non-negative integer number of samples", repr(tau))
    Ts = float(N.dt)
    n_w, n_u = E_ref.shape[1], N.ninputs
    Wf = W_f if W_f.ninputs == n_w else control.append(*([W_f] * n_w))
    if commute:
        wu = W_f if W_u is None else W_u
        Wu = control.append(*([wu] * n_u)) if n_u > 1 else wu
        act = N * Wu
    else:
        act = N
    # Advance the control path by k = min(tau, r) samples (r its relative degree)
    # and delay the reference by tau - k instead: the closed loop is multiplied by
    # the all-pass z^k, so the norm and the optimal Q are unchanged. With tau >= r,
    # D12 becomes the (full-rank) leading Markov parameter -- the discrete problem
    # is regular (trap 3); with tau < r the path keeps relative degree r - tau
    # (D12 = 0, a singular problem: less preview than the plant's delay).
    r = relative_degree(act)
    k = min(int(tau), r)
    aa, ba, ca, da = ss_data(act)
    if k > 0:
        ca, da = ca @ np.linalg.matrix_power(aa, k), ca @ np.linalg.matrix_power(aa, k - 1) @ ba
    act = make_ss(aa, ba, ca, da, Ts)
    ref = make_ss(*ss_data(delay(tau - k, n_w, Ts) * Wf), Ts)
    A, Bs, Cs, Ds = _blocks(ref, act, dt=Ts)
    C = np.hstack([E_ref @ Cs[0], -C_perf @ Cs[1]])
    B = scipy.linalg.block_diag(Bs[0], Bs[1])
    D = np.hstack([E_ref @ Ds[0], -C_perf @ Ds[1]])
    row = make_ss(A, B, C, D, Ts)
    if isinstance(W_e, control.StateSpace):
        row = W_e * row
    else:
        W_e = np.atleast_2d(W_e)
        row = make_ss(row.A, row.B, W_e @ row.C, W_e @ row.D, Ts)
    a, b, c, d = ss_data(row)
    if commute:
        cy, dy = np.zeros((n_w, a.shape[0])), np.hstack([np.eye(n_w), np.zeros((n_w, n_u))])
        P = make_ss(a, b, np.vstack([c, cy]), np.vstack([d, dy]), Ts)
    else:
        # y = W_f w: append the weight's states once more for the measurement
        wa, wb, wc, wd = ss_data(Wf)
        A2 = scipy.linalg.block_diag(a, wa)
        B2 = np.vstack([b, np.hstack([wb, np.zeros((wb.shape[0], n_u))])])
        C2 = np.block([[c, np.zeros((c.shape[0], wa.shape[0]))],
                       [np.zeros((n_w, a.shape[0])), wc]])
        D2 = np.vstack([d, np.hstack([wd, np.zeros((n_w, n_u))])])
        P = make_ss(A2, B2, C2, D2, Ts)
    return GeneralizedPlant(P, n_w, n_u, info={"tau": tau, "commuted": commute, "advance": k,
                                               "relative_degree": r})


def relative_degree(sys: control.StateSpace, rtol: float = 1e-9) -> int:
    """Relative degree of a discrete system: first non-negligible Markov parameter.

    Paper Sec. 5.2 (``tau >= 2`` there): a preview of at least this makes the
    preview problem regular (:func:`tracking_plant`); a shorter one is singular
    but still solvable.

    Parameters
    ----------
    sys : control.StateSpace
    rtol : float
        A Markov parameter ``C A^(k-1) B`` counts as zero below ``rtol`` times the
        largest of the first ``n + 1``.

    Returns
    -------
    int

    Raises
    ------
    InputError
        If no Markov parameter has full rank.
    """
    A, B, C, D = ss_data(sys)
    marks = [D]
    M = B
    for _ in range(A.shape[0]):
        marks.append(C @ M)
        M = A @ M
    scale = max(np.abs(m).max() for m in marks)
    for k, m in enumerate(marks):
        if np.abs(m).max() > rtol * scale and np.linalg.matrix_rank(m, rtol * scale) == min(
                m.shape):
            return k
    raise fail("sys", "a system with a full-rank Markov parameter", "none found")


def preview_plant(model: ModalModel, *, Lt: np.ndarray, W_r0: Any, W_e: Any, tau: int,
                  Ts: float, ref_modes: Sequence[int] = (0,), cancel_sampling_zeros: bool = True,
                  rigid: str = "coprime", F: np.ndarray | None = None) -> GeneralizedPlant:
    """The standard plant of paper eq. (9) for the global preview feedforward problem.

    ::

        e~ = W_e Lt (z^-tau E_0 W_r0 w - N u)      E_0 = I[:, ref_modes]
        y  = w            (W_r0 SISO: moved to the output side, exact)
        K  = M Q          (G_eta = N M^-1, rigid="coprime")

    With ``Lt.T @ Lt = Upsilon`` (Lemma 1, eq. 6), ``||F_l(P, Q)||_inf`` is the
    weighted spatial induced norm of eq. (7).

    Parameters
    ----------
    model : ModalModel
        Design model (modal damping when cancelling sampling zeros).
    Lt : array_like, shape (n_m, n_m)
        Spatial factor from :func:`spatial_hinf.spatial_factor`.
    W_r0 : control.StateSpace
        Stable SISO reference weight (continuous: discretised by ZOH).
    W_e : array_like or control.StateSpace
        Output weight (``n_m x n_m`` matrix or stable filter).
    tau : int
        Preview in samples (>= 0).
    Ts : float
        Sample time (paper: 1e-4 s).
    ref_modes : sequence of int
        Modes whose reference is non-zero (paper: the heave mode 0).
    cancel_sampling_zeros : bool
        See :func:`design_model`.
    rigid : {"coprime"}
        Treatment of the rigid-body poles: exact coprime reparametrisation.
    F : array_like, optional
        Stabilising state feedback for the coprime factors (automatic if omitted).

    Returns
    -------
    GeneralizedPlant
        With ``info`` holding ``N``, ``M``, ``F`` and the design model ``G``.

    Raises
    ------
    InputError
        Bad ``tau``, ``Lt`` size, unstable or non-SISO ``W_r0``, ``Ts`` above Nyquist.
    """
    if not isinstance(tau, (int, np.integer)) or isinstance(tau, bool) or tau < 0:
        raise fail("tau", "a non-negative integer number of samples", repr(tau))
    n = model.n_modes
    Lt = as_array("Lt", Lt, shape=(n, n))
    refs = np.asarray(list(ref_modes), dtype=int)
    if refs.size == 0 or np.any(refs < 0) or np.any(refs >= n):
        raise fail("ref_modes", f"mode indices in [0, {n})", refs.tolist())
    if rigid != "coprime":
        raise fail("rigid", "'coprime'", repr(rigid))
    Ts = check_positive("Ts", Ts)
    G = design_model(model, Ts, cancel_sampling_zeros=cancel_sampling_zeros)
    Wf = discrete_weight("W_r0", W_r0, Ts, siso=True)
    We = W_e if isinstance(W_e, control.StateSpace) else as_array("W_e", W_e, shape=(None, n))
    if isinstance(We, control.StateSpace):
        We = discrete_weight("W_e", We, Ts, siso=False)
    F = rigid_feedback(model, G) if F is None else F
    N, M = coprime_factors(G, F)
    P = tracking_plant(N, Lt, Lt[:, refs], W_f=Wf, W_e=We, tau=int(tau))
    return GeneralizedPlant(P.sys, P.nmeas, P.ncon,
                            info={**P.info, "N": N, "M": M, "F": F, "G": G, "W_r0": Wf,
                                  "ref_modes": refs.tolist()})
