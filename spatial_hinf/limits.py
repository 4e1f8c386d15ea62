"""Performance limits of a layout: the best any force sequence can do (issue 16).

Over a finite horizon from rest, the errors of the wafer stage are linear in the
total actuator forces ``u(0), ..., u(n-1)``. Minimising a convex figure of those
errors over *all* force sequences -- non-causal, with full knowledge of the
reference and of the point-of-interest path -- gives a number no feedforward of
any kind can beat on the same truth:

* ``"peak_ez"``: ``min_u max_k |e_z(rho(k), k)|`` (a linear program);
* ``"peak_wafer_rms"``: ``min_u max_k RMS_wafer(k)``, position independent (an SOCP);
* ``"rms_wafer"``: ``min_u sqrt(mean_k RMS_wafer(k)^2)`` (a QP).

A feedback loop does not move these limits: over a finite horizon from rest the
map from the feedforward ``u_ff`` to the total force ``u`` is
``(I + K G)^{-1} (I + K P)``, lower block-triangular with invertible diagonal, so
every total force sequence is reached by exactly one feedforward sequence
(:func:`feedforward_for_forces`).

Well-posedness
--------------
Written in metres with the rigid-body displacement as a state, the errors
(1e-7 m) are differences of positions of 1e-3 m and the programs are
ill-conditioned. Here every unknown is a *deviation* in units of order one:

* rigid-body modes: ``d(k) = c_r (eta_r(k) - E_0 r(k)) / ell``, the deviation
  from the reference motion (heave shape exactly 1, tilts exactly affine, the
  library's normalisation), in ``ell = 1 nm`` at the wafer edge (``c_r`` the
  peak of each shape over the wafer). The exact ZOH double integrator
  ``eta(k+1) - 2 eta(k) + eta(k-1) = Ts^2/2 R_r (u(k) + u(k-1))`` becomes a
  banded equality whose right-hand side is the reference's second difference;
* flexible modes: ``[c_f eta_f / ell; c_f eta_f' / (omega_f ell)]``, whose ZOH
  transition matrix is close to a rotation (norm ~ 1);
* forces in units of the peak rigid-body force ``f_s`` of the move.

The errors are then rows ``-[L_r(rho)/c_r, L_f(rho)/c_f] y(k)`` of the scaled
modal deviations ``y(k)``, and the wafer RMS is ``||F y(k)||`` with
``F^T F`` the scaled spatial Gram of the quadrature that :func:`simulate`
uses. The programs are sparse (banded in time) and solved by Clarabel directly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ._validate import as_array, as_points, check_positive, fail
from .errors import SolverError
from .lti import dlsim, inverse, make_ss, ss_data
from .modal import ModalModel

__all__ = [
    "CRITERIA",
    "ForceSequence",
    "PerformanceLimit",
    "feedforward_for_forces",
    "performance_limit",
]

#: The convex figures a limit can be computed for (see the module docstring).
CRITERIA = ("peak_ez", "peak_wafer_rms", "rms_wafer")

#: Length unit of the scaled programs (m): errors of the stage are nanometres.
_ELL = 1e-9


@dataclass(frozen=True)
class ForceSequence:
    """A precomputed feedforward: the force sequence itself, run by :func:`simulate`.

    Stands in for a :class:`FeedforwardDesign` in the closed loop of paper
    Sec. 5.2 (the forces are fed as they are, without preview shift).

    Parameters
    ----------
    u : array_like, shape (n_samples, n_u)
        Feedforward forces (N), one row per sample of the reference.
    Ts : float
        Sample time (s).
    tau : int
        Preview the sequence claims (0: it is already aligned with the reference).

    Raises
    ------
    InputError
        On non-finite forces or a non-positive sample time.
    """

    u: np.ndarray
    Ts: float
    tau: int = 0

    def __post_init__(self) -> None:
        u = as_array("u", self.u, ndim=2)
        u.setflags(write=False)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "Ts", check_positive("Ts", self.Ts))

    def apply(self, r: np.ndarray) -> np.ndarray:
        """The stored forces for a reference of the same length.

        Parameters
        ----------
        r : array_like, shape (n_samples,)

        Returns
        -------
        numpy.ndarray, shape (n_samples, n_u)

        Raises
        ------
        InputError
            If the reference has another length than the force sequence.
        """
        r = as_array("r", r, ndim=1)
        if r.size != self.u.shape[0]:
            raise fail("r", f"a reference of {self.u.shape[0]} samples (the force sequence)",
                       f"{r.size} samples")
        return self.u.copy()


@dataclass(frozen=True)
class PerformanceLimit:
    """The best figure any force sequence reaches on a truth (a convex program's optimum).

    The floor against which the designs of paper Sec. 5.2 are judged.

    Attributes
    ----------
    criterion : str
        One of :data:`CRITERIA`.
    value : float
        The program's optimum (m): a lower bound for the figure of every
        feedforward on this truth, reference, path and actuator set (up to the
        solver tolerance, see ``dual_value``).
    dual_value : float
        The dual objective (m): a certified lower bound up to dual feasibility.
    achieved : float
        The figure of the optimal forces in an independent simulation
        (:func:`spatial_hinf.simulation.simulate`, m): what the forces deliver.
    u : numpy.ndarray, shape (n, n_u)
        Optimal total forces (N).
    e_z : numpy.ndarray, shape (n,)
        Claimed error at the point of interest (m).
    rms_wafer : numpy.ndarray, shape (n,)
        Claimed wafer RMS error at each sample (m).
    force_limit : float or None
        Bound on ``|u|`` per actuator (N) the program respected.
    status : str
        Clarabel's status.
    solve_time : float
        Seconds in the solver (setup and solve).
    residual : float
        ``max_k |e_z,claimed - e_z,simulated|`` (m; the wafer RMS for the wafer
        criteria): how well the independent simulation reproduces the claim.
    u_ff : numpy.ndarray or None
        The feedforward that makes the given feedback loop produce ``u``.
    metrics : dict
        The simulated metrics of the optimal forces (as :class:`SimulationResult`).
    """

    criterion: str
    value: float
    dual_value: float
    achieved: float
    u: np.ndarray
    e_z: np.ndarray
    rms_wafer: np.ndarray
    force_limit: float | None
    status: str
    solve_time: float
    residual: float
    u_ff: np.ndarray | None = None
    metrics: dict = field(default_factory=dict)


def _wafer_factor(Lw: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Upper-triangular ``F`` with ``F^T F = Lw^T diag(w / sum w) Lw`` (Cholesky).

    The triangular factor gives the wafer cones half the nonzeros of a symmetric
    square root and, measured, a better-conditioned KKT system; a Gram matrix that
    is only semi-definite falls back to the eigenvalue square root.
    """
    G = Lw.T @ (Lw * (w / w.sum())[:, None])
    G = 0.5 * (G + G.T)
    try:
        return np.linalg.cholesky(G).T
    except np.linalg.LinAlgError:
        ev, V = np.linalg.eigh(G)
        return np.sqrt(np.clip(ev, 0.0, None))[:, None] * V.T


class ForceProgram:
    """The scaled, sparse conic program over force sequences for one modal model.

    Variables ``x = [u' (n-1, n_u) | x(k) = [d; w~; xi] (n, 2 n_m) | t...]`` (time
    major within each block); ``u'(n-1)`` is absent (it affects no error inside
    the horizon). See the module docstring for the scaling.
    """

    def __init__(self, model: ModalModel, L_rho: np.ndarray, Lw: np.ndarray, w: np.ndarray,
                 r: np.ndarray, Ts: float, *, static_rho: np.ndarray | None = None) -> None:
        nr, nm, nu = model.n_rigid, model.n_modes, model.n_inputs
        Dm = model.damping_matrix
        if nr == 0 or np.any(Dm[:nr] != 0) or np.any(Dm[:, :nr] != 0):
            raise fail("model", "rigid-body modes (first n_rigid, undamped, uncoupled)",
                       f"n_rigid = {nr}")
        n = r.size
        nf = nm - nr
        self.n, self.nr, self.nf, self.nu = n, nr, nf, nu
        c = np.maximum(np.abs(Lw).max(axis=0), 1e-300)  # peak of each shape on the wafer
        self.c = c
        Rr, Rf = model.R[:nr], model.R[nr:]
        # force unit: the peak of the rigid-body force R_r^+ [a; 0; 0] of the move
        acc = np.diff(r, 2) / Ts ** 2
        u_rb = np.outer(acc, np.linalg.pinv(Rr)[:, 0])
        self.fs = max(float(np.abs(u_rb).max()), 1e-12)
        # flexible block: scaled continuous model, exact ZOH
        wf = model.omega[nr:]
        S = np.r_[c[nr:], c[nr:] / wf] / _ELL
        Ac = np.block([[np.zeros((nf, nf)), np.eye(nf)],
                       [-np.diag(wf ** 2), -Dm[nr:, nr:]]])
        Bc = np.vstack([np.zeros((nf, nu)), Rf]) * self.fs
        Ac = S[:, None] * Ac / S[None, :]
        Bc = S[:, None] * Bc
        M = np.zeros((2 * nf + nu, 2 * nf + nu))
        M[:2 * nf, :2 * nf], M[:2 * nf, 2 * nf:] = Ac * Ts, Bc * Ts
        E = sla.expm(M)
        # expm fills the exact zeros of uncoupled modes with rounding (1e-29 against 1):
        # drop what lies below the double-precision resolution of each row
        E[np.abs(E) < 1e-14 * np.abs(E).max(axis=1, keepdims=True)] = 0.0
        Ad, Bd = sp.csr_matrix(E[:2 * nf, :2 * nf]), sp.csr_matrix(E[:2 * nf, 2 * nf:])
        # rigid block [d; w~]: d(k+1) = d(k) + w~(k) + h u'(k),
        # w~(k+1) = w~(k) + 2 h u'(k) - c E_0 (r(k+2) - 2 r(k+1) + r(k)) / ell,
        # the exact ZOH double integrator in deviation from the reference motion
        # (w~ = c (Ts eta_r' - E_0 (r(k+1) - r(k))) / ell: a velocity deviation per sample)
        h = (c[:nr, None] * Ts ** 2 / 2 * Rr * self.fs) / _ELL
        Ar = np.block([[np.eye(nr), np.eye(nr)], [np.zeros((nr, nr)), np.eye(nr)]])
        Akd = sp.block_diag([sp.csr_matrix(Ar), Ad], format="csr")
        Bkd = sp.vstack([sp.csr_matrix(np.vstack([h, 2 * h])), Bd], format="csr")
        self.nx = nx = 2 * nr + 2 * nf
        self.ix = (n - 1) * nu
        self.nvar = self.ix + n * nx
        e0 = np.zeros(nx)
        e0[nr] = c[0] / _ELL  # the reference drives the heave velocity deviation
        rr = np.concatenate([r, [r[-1]]])
        x0 = np.zeros(nx)
        x0[0] = -c[0] * r[0] / _ELL
        x0[nr] = -c[0] * (r[1] - r[0]) / _ELL
        # x(k+1) - A x(k) - B u'(k) = -e0 (second difference of r), x(0) = x0
        shift_next = sp.eye(n - 1, n, 1, format="csr")
        shift_cur = sp.eye(n - 1, n, 0, format="csr")
        Ax = sp.vstack([sp.kron(shift_next, sp.identity(nx)) - sp.kron(shift_cur, Akd),
                        sp.kron(sp.eye(1, n), sp.identity(nx))])
        Axu = sp.vstack([-sp.kron(sp.identity(n - 1), Bkd),
                         sp.csr_matrix((nx, (n - 1) * nu))])
        self.A_eq = sp.hstack([Axu, Ax], format="csc")
        self.b_eq = np.concatenate([-np.kron(np.diff(rr, 2), e0), x0])
        # outputs: y(k) = [d(k); xi_q(k)] (scaled modal deviations eta - E_0 r)
        base = self.ix + np.arange(n)[:, None] * nx
        cols = np.concatenate([base + np.arange(nr), base + 2 * nr + np.arange(nf)], axis=1)
        self.ycols = cols  # (n, nm)
        # e_z(k) / ell = -(L(rho_k) / c) y(k) - static_rho(k) u(k) f_s / ell
        Ez = sp.csr_matrix(((-L_rho / c).ravel(), (np.repeat(np.arange(n), nm), cols.ravel())),
                           shape=(n, self.nvar))
        if static_rho is not None:
            Sr = static_rho[:n - 1] * self.fs / _ELL
            rows = np.repeat(np.arange(n - 1), nu)
            ucol = np.arange((n - 1) * nu)
            Ez = Ez - sp.csr_matrix((Sr.ravel(), (rows, ucol)), shape=(n, self.nvar))
        self.Ez = Ez.tocsc()
        self.F = _wafer_factor(Lw / c, w)

    # ---------------------------------------------------------------- pieces
    def wafer_rows(self) -> sp.csr_matrix:
        """``blockdiag(F)`` applied to ``y``: row block ``k`` is ``F y(k)``."""
        n, nm = self.n, self.nr + self.nf
        rows = np.repeat(np.arange(n * nm).reshape(n, nm), nm, axis=1).reshape(n, nm, nm)
        cols = np.repeat(self.ycols[:, None, :], nm, axis=1)
        vals = np.broadcast_to(self.F, (n, nm, nm))
        return sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())),
                             shape=(n * nm, self.nvar))

    def u_of(self, x: np.ndarray) -> np.ndarray:
        """Forces (N) from a solution vector (the last sample held at zero)."""
        u = x[:self.ix].reshape(self.n - 1, self.nu) * self.fs
        return np.vstack([u, np.zeros((1, self.nu))])

    def outputs(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Claimed ``e_z`` and wafer RMS (m) of a solution vector."""
        ez = (self.Ez @ x[:self.nvar]) * _ELL
        y = x[self.ycols]
        return ez, np.linalg.norm(y @ self.F.T, axis=1) * _ELL

    # ----------------------------------------------------------------- solve
    def solve(self, *, peak_ez: float = 0.0, peak_wafer_rms: float = 0.0,
              rms_wafer: float = 0.0, force_limit: float | None = None,
              force_rate: float = 0.0, tol: float = 1e-6) -> dict[str, Any]:
        """Minimise a non-negative combination of the three figures (scaled units).

        ``peak_ez * t_ez + peak_wafer_rms * t_w + rms_wafer * mean_k ||F y(k)||^2
        + force_rate * mean_k ||u'(k+1) - u'(k)||^2`` subject to the dynamics and
        ``|u| <= force_limit``.
        """
        n, nu, nv = self.n, self.nu, self.nvar
        nt = int(peak_ez > 0) + int(peak_wafer_rms > 0)
        N = nv + nt
        q = np.zeros(N)
        Pblocks = []
        A_rows = [sp.hstack([self.A_eq, sp.csc_matrix((self.A_eq.shape[0], nt))])]
        b_rows = [self.b_eq]
        cones: list[Any] = [clarabel_cone("zero", self.A_eq.shape[0])]
        j = nv
        if peak_ez > 0:
            # |Ez x| <= t: [Ez, -1; -Ez, -1] x <= 0
            tcol = sp.csc_matrix((np.ones(n), (np.arange(n), np.full(n, j - nv))),
                                 shape=(n, nt))
            A_rows.append(sp.bmat([[self.Ez, -tcol], [-self.Ez, -tcol]]))
            b_rows.append(np.zeros(2 * n))
            cones.append(clarabel_cone("nonneg", 2 * n))
            q[j] = peak_ez
            j += 1
        if force_limit is not None:
            m = (n - 1) * nu
            Iu = sp.hstack([sp.identity(m), sp.csc_matrix((m, N - m))])
            A_rows.append(sp.vstack([Iu, -Iu]))
            b_rows.append(np.full(2 * m, force_limit / self.fs))
            cones.append(clarabel_cone("nonneg", 2 * m))
        if peak_wafer_rms > 0:
            # one cone (t, F y(k)) per sample: rows k (nm + 1) and k (nm + 1) + 1 + i
            W = self.wafer_rows().tocoo()
            nm = self.nr + self.nf
            rows = (W.row // nm) * (nm + 1) + 1 + W.row % nm
            Wc = sp.csc_matrix((-W.data, (rows, W.col)), shape=(n * (nm + 1), N))
            Tc = sp.csc_matrix((-np.ones(n), (np.arange(n) * (nm + 1), np.full(n, j))),
                               shape=(n * (nm + 1), N))
            A_rows.append(Wc + Tc)
            b_rows.append(np.zeros(n * (nm + 1)))
            cones += [clarabel_cone("soc", nm + 1)] * n
            q[j] = peak_wafer_rms
            j += 1
        if rms_wafer > 0:
            W = self.wafer_rows()
            Pblocks.append((2.0 * rms_wafer / n) * (W.T @ W))
        if force_rate > 0:
            m = (n - 1) * nu
            Dd = sp.kron(sp.diags([-1.0, 1.0], [0, 1], shape=(n - 2, n - 1)), sp.identity(nu))
            Du = sp.hstack([Dd, sp.csc_matrix((Dd.shape[0], nv - m))])
            Pblocks.append((2.0 * force_rate / n) * (Du.T @ Du))
        P = sp.csc_matrix((N, N))
        for blk in Pblocks:
            P = P + sp.block_diag([blk, sp.csc_matrix((N - nv, N - nv))], format="csc")
        P = sp.triu(P, format="csc")
        A = sp.vstack(A_rows, format="csc")
        b = np.concatenate(b_rows)
        return _clarabel(P, q, A, b, cones, tol)


def clarabel_cone(kind: str, dim: int) -> Any:
    """A Clarabel cone object (``"zero"``, ``"nonneg"`` or ``"soc"``) of dimension ``dim``."""
    import clarabel

    return {"zero": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT,
            "soc": clarabel.SecondOrderConeT}[kind](dim)


def _merge_cones(cones: list[Any]) -> list[Any]:
    """Merge consecutive cones of the same scalar kind (fewer, larger blocks)."""
    import clarabel

    out: list[Any] = []
    for c in cones:
        if out and type(c) is type(out[-1]) and isinstance(
                c, (clarabel.ZeroConeT, clarabel.NonnegativeConeT)):
            out[-1] = type(c)(out[-1].dim + c.dim)
        else:
            out.append(c)
    return out


def _clarabel(P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, b: np.ndarray,
              cones: list[Any], tol: float) -> dict[str, Any]:
    import clarabel

    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_gap_abs = st.tol_gap_rel = tol
    st.tol_feas = tol
    st.max_iter = 200
    st.max_threads = 1
    # the rigid-body integrators make the KKT matrix's spread grow with the horizon
    # squared; a larger static regularisation keeps its factorisation stable (the
    # claim is re-checked by an independent simulation of the forces)
    st.static_regularization_constant = 1e-7
    t0 = time.perf_counter()
    solver = clarabel.DefaultSolver(P, q, A, b, _merge_cones(cones), st)
    sol = solver.solve()
    dt = time.perf_counter() - t0
    status = str(sol.status)
    if status not in ("Solved", "AlmostSolved"):
        raise SolverError(f"Clarabel: status {status} after {sol.iterations} iterations "
                          f"({dt:.1f} s); try a looser force_limit or a shorter horizon")
    return {"x": np.asarray(sol.x), "obj": float(sol.obj_val), "dual": float(sol.obj_val_dual),
            "status": status, "time": dt, "iterations": int(sol.iterations)}


def _window(reference: Any, n: int) -> Any:
    """The first ``n`` samples of a :class:`Reference`."""
    import dataclasses

    return dataclasses.replace(reference, t=reference.t[:n], r=reference.r[:n],
                               v=reference.v[:n], a=reference.a[:n])


def feedforward_for_forces(u: np.ndarray, truth_sensors: control.StateSpace,
                           feedback: control.StateSpace,
                           predictor: control.StateSpace) -> np.ndarray:
    """The feedforward that makes the loop of paper Sec. 5.2 produce the total forces ``u``.

    With ``u = u_ff + K (P u_ff - G u)`` (``G`` the truth on the local sensors,
    ``P`` the predictor, ``K`` the feedback): ``(I + K P) u_ff = (I + K G) u``.
    ``(I + K P)^{-1}`` is the input sensitivity of ``K`` on ``P``, stable when
    ``K`` stabilises the predictor.

    Parameters
    ----------
    u : array_like, shape (n, n_u)
        Total forces (N).
    truth_sensors : control.StateSpace
        Discrete truth from the forces to the local sensors.
    feedback, predictor : control.StateSpace
        As in :func:`simulate` (discrete, same sample time).

    Returns
    -------
    numpy.ndarray, shape (n, n_u)

    Raises
    ------
    InputError
        On non-finite forces.
    """
    u = as_array("u", u, ndim=2)
    v = u + dlsim(feedback, dlsim(truth_sensors, u))
    ak, bk, ck, dk = ss_data(feedback)
    ap, bp, cp, dp = ss_data(predictor)
    nu = u.shape[1]
    # S = I + K P in series form, state [x_p; x_k]
    A = np.block([[ap, np.zeros((ap.shape[0], ak.shape[0]))], [bk @ cp, ak]])
    B = np.vstack([bp, bk @ dp])
    C = np.hstack([dk @ cp, ck])
    D = np.eye(nu) + dk @ dp
    return dlsim(inverse(make_ss(A, B, C, D, feedback.dt)), v)


def performance_limit(stage: Any, reference: Any, rho: np.ndarray, *,
                      criterion: str = "peak_ez", actuator_xy: np.ndarray | None = None,
                      sensor_xy: np.ndarray | None = None, force_limit: float | None = None,
                      feedback: control.StateSpace | None = None,
                      predictor: Any = None, n_wafer: int = 24, horizon: float | None = None,
                      tol: float = 1e-6) -> PerformanceLimit:
    """The best figure any force sequence reaches on the truth (paper Sec. 5.2 setting).

    Minimises ``criterion`` (one of :data:`CRITERIA`) over every sequence of
    total actuator forces on the truth (all its modes) over the reference's
    horizon, from rest -- a lower bound for every feedforward, causal or not,
    that knows the reference and ``rho(t)`` in advance, up to the solver tolerance
    (relative ~1e-5 on the value; see the module docstring
    for why feedback does not change it and how the program is scaled).

    Parameters
    ----------
    stage : WaferStage
        The truth.
    reference : Reference
        ``r_z`` and its sample time.
    rho : array_like, shape (n, 2)
        Point of interest at every sample (used by ``"peak_ez"`` and reported).
    criterion : {"peak_ez", "peak_wafer_rms", "rms_wafer"}
        The figure minimised.
    actuator_xy, sensor_xy : array_like, optional
        Control actuators and local sensors (default: the stage's local layout).
    force_limit : float, optional
        Bound on every actuator's force (N).
    feedback, predictor : optional
        If given (as for :func:`simulate`), also return the feedforward ``u_ff``
        that makes this loop produce the optimal forces, and verify with it.
    n_wafer : int
        Gauss order of the wafer quadrature (as :func:`simulate`).
    horizon : float, optional
        Solve over the first ``horizon`` seconds only (default: the whole
        reference). Dropping the later samples' constraints relaxes the
        program, so the peak limits stay lower bounds of the full-horizon
        figures; the time-RMS limit is normalised by the *full* number of
        samples, ``sqrt(min sum_window RMS^2 / n)``, a lower bound for the same
        reason. The check simulates the window.
    tol : float
        Clarabel's feasibility and gap tolerances in the scaled units (nm, so
        1e-6 is 1e-15 m); tighter than the regularised KKT system resolves, the
        interior-point steps stall.

    Returns
    -------
    PerformanceLimit

    Raises
    ------
    InputError
        On an unknown criterion, a non-positive force limit or mismatched lengths.
    SolverError
        If Clarabel does not solve the program (e.g. infeasible force limit).
    """
    from .simulation import simulate

    if criterion not in CRITERIA:
        raise fail("criterion", "one of " + ", ".join(map(repr, CRITERIA)), repr(criterion))
    if force_limit is not None:
        force_limit = check_positive("force_limit", force_limit)
    n_full = reference.r.size
    rho = as_array("rho", rho, shape=(n_full, 2))
    n = n_full
    if horizon is not None:
        n = min(n_full, int(round(check_positive("horizon", horizon) / reference.Ts)))
        reference = _window(reference, n)
        rho = rho[:n]
    if n < 3:
        raise fail("horizon", "at least 3 samples", n)
    a_xy = stage.local_actuator_xy if actuator_xy is None else as_points("actuator_xy",
                                                                         actuator_xy)
    s_xy = stage.local_sensor_xy if sensor_xy is None else as_points("sensor_xy", sensor_xy)
    if (feedback is None) != (predictor is None):
        raise fail("feedback/predictor", "both or neither",
                   "only feedback" if predictor is None else "only predictor")
    truth = stage.truth_model(sensor_xy=s_xy, actuator_xy=a_xy)
    pts, w = stage.wafer.quadrature("gauss", n_wafer)
    prog = ForceProgram(truth, stage.truth_shapes(rho), stage.truth_shapes(pts), w,
                    np.asarray(reference.r, float), float(reference.Ts))
    sol = prog.solve(force_limit=force_limit, tol=tol, **{criterion: 1.0})
    x = sol["x"]
    u = prog.u_of(x)
    ez, rw = prog.outputs(x)
    if criterion == "rms_wafer":
        value = float(np.sqrt(max(sol["obj"], 0.0) * n / n_full)) * _ELL
        dual = float(np.sqrt(max(sol["dual"], 0.0) * n / n_full)) * _ELL
    else:
        # the figures are non-negative: a negative optimum is the solver's rounding of 0
        value, dual = max(sol["obj"], 0.0) * _ELL, max(sol["dual"], 0.0) * _ELL
    u_ff = None
    if feedback is not None:
        pred = predictor.discretize(reference.Ts) if isinstance(predictor, ModalModel) \
            else predictor
        u_ff = feedforward_for_forces(u, truth.discretize(reference.Ts), feedback, pred)
        sim = simulate(ForceSequence(u_ff, reference.Ts), stage, reference, rho,
                       feedback=feedback, predictor=pred, actuator_xy=a_xy, sensor_xy=s_xy,
                       n_wafer=n_wafer)
    else:
        sim = simulate(ForceSequence(u, reference.Ts), stage, reference, rho,
                       actuator_xy=a_xy, sensor_xy=s_xy, n_wafer=n_wafer)
    achieved = (float(np.sqrt(np.sum(sim.rms_wafer ** 2) / n_full))
                if criterion == "rms_wafer" else float(sim.metrics[criterion]))
    claimed, simulated = (ez, sim.e_z) if criterion == "peak_ez" else (rw, sim.rms_wafer)
    residual = float(np.max(np.abs(claimed - simulated)))
    return PerformanceLimit(criterion, float(value), float(dual), achieved, u, ez,
                            rw, force_limit, sol["status"], sol["time"], residual, u_ff,
                            dict(sim.metrics))
