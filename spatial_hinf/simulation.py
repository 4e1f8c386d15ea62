"""The wafer-stage study of paper Sec. 5.2: global vs local feedforward on the truth.

The *truth* (all modes of :class:`spatial_hinf.WaferStage`, not the fitted model)
is simulated in discrete time (exact ZOH at ``Ts``) with

* the feedforward ``u_ff = K r`` fed the reference ``tau`` (+1/2) samples ahead;
* a stabilising, rigid-body decoupled feedback of about 100 Hz bandwidth on the
  4 local sensors, acting on the error w.r.t. the model-predicted local outputs
  (so it stays out of the way of the feedforward during the motion and only
  counteracts drift, paper Sec. 5.2);
* a 4th-order point-to-point reference ``r_z(t)`` (Fig. 10) and a point of
  interest ``rho(t)`` sweeping back and forth over the wafer.

Outputs: forces, local sensor errors (Fig. 11), ``e_z(t) = r_z(t) - z(rho(t), t)``
with the truth's mode shapes (Fig. 12) and the spatial RMS error over the wafer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from ._validate import as_array, check_positive, fail
from .feedforward import FeedforwardDesign
from .lti import bilinear_c2d, dlsim, make_ss, spectral_bound, ss_data
from .modal import ModalModel
from .plant import tf_ss
from .wafer_stage import WaferStage

__all__ = [
    "Reference",
    "RigidBodyFeedforward",
    "SimulationResult",
    "ForceSequence",
    "control_layout",
    "PerformanceLimit",
    "feedback_controller",
    "local_predictor",
    "performance_limit",
    "physical_floor",
    "point_of_interest",
    "point_to_point",
    "simulate",
]


@dataclass(frozen=True)
class Reference:
    """A sampled reference trajectory ``r_z(k Ts)`` with its derivatives (paper Fig. 10).

    Attributes
    ----------
    t : numpy.ndarray
        Time in s.
    r, v, a : numpy.ndarray
        Position (m), velocity (m/s), acceleration (m/s^2).
    Ts : float
        Sample time.
    """

    t: np.ndarray
    r: np.ndarray
    v: np.ndarray
    a: np.ndarray
    Ts: float


def point_to_point(stroke: float = 1e-3, velocity: float = 0.05, acceleration: float = 5.0,
                   jerk: float = 5e3, snap: float = 1e7, *, Ts: float = 1e-4,
                   t_start: float = 0.02, duration: float = 0.3) -> Reference:
    """Fourth-order (snap-limited) point-to-point move in z (paper Fig. 10).

    Built as a velocity pulse of width ``stroke / velocity`` convolved with unit
    boxes of widths ``velocity/acceleration``, ``acceleration/jerk`` and
    ``jerk/snap``: each convolution bounds one more derivative.

    Parameters
    ----------
    stroke : float
        Move length in m (non-zero).
    velocity, acceleration, jerk, snap : float
        Bounds (SI units), all positive.
    Ts : float
        Sample time.
    t_start : float
        Start of the move (s).
    duration : float
        Total simulated time (s); must contain the move.

    Returns
    -------
    Reference

    Raises
    ------
    InputError
        On a zero stroke, non-positive bounds, or a move longer than ``duration``.
    """
    stroke = float(stroke)
    if not np.isfinite(stroke) or stroke == 0.0:
        raise fail("stroke", "a non-zero finite move length in m", stroke)
    v, a = check_positive("velocity", velocity), check_positive("acceleration", acceleration)
    j, s = check_positive("jerk", jerk), check_positive("snap", snap)
    Ts = check_positive("Ts", Ts)
    widths = [abs(stroke) / v, v / a, a / j, j / s]
    n = int(round(check_positive("duration", duration) / Ts))
    k0 = int(round(check_positive("t_start", t_start, strict=False) / Ts))
    vel = np.ones(max(1, int(round(widths[0] / Ts)))) * np.sign(stroke) * v
    for w in widths[1:]:
        m = max(1, int(round(w / Ts)))
        vel = np.convolve(vel, np.ones(m) / m)
    vel *= stroke / (vel.sum() * Ts)  # exact stroke after rounding of the widths
    if k0 + vel.size + 1 > n:
        raise fail("duration", f"at least {(k0 + vel.size + 1) * Ts:.4f} s (start + move)",
                   duration)
    vz = np.zeros(n)
    vz[k0:k0 + vel.size] = vel
    r = np.concatenate([[0.0], np.cumsum(vz)[:-1]]) * Ts
    acc = np.gradient(vz, Ts)
    return Reference(np.arange(n) * Ts, r, vz, acc, Ts)


def point_of_interest(t: np.ndarray, center: tuple[float, float], radius: float, *,
                      period: float = 0.1, amplitude: float = 0.85,
                      wafer: Any = None) -> np.ndarray:
    """Point of interest ``rho(t)`` sweeping back and forth across the wafer (Fig. 10).

    ``x`` follows a triangle wave over ``+- amplitude * radius`` about the centre
    with the given period, ``y`` a slower sine of half that amplitude.

    Parameters
    ----------
    t : array_like
        Times in s.
    center, radius : tuple, float
        The wafer disc.
    period : float
        Period of the x sweep in s.
    amplitude : float
        Fraction of the radius swept.
    wafer : Disc, optional
        If given, every point is checked to lie on it.

    Returns
    -------
    numpy.ndarray, shape (n, 2)

    Raises
    ------
    InputError
        If the path leaves the wafer.
    """
    t = as_array("t", t, ndim=1)
    period = check_positive("period", period)
    ph = (t / period) % 1.0
    tri = 4 * np.abs(ph - 0.5) - 1.0
    x = center[0] + amplitude * radius * tri
    y = center[1] + 0.5 * amplitude * radius * np.sin(2 * np.pi * t / (3.1 * period))
    xy = np.column_stack([x, y])
    d = np.hypot(x - center[0], y - center[1])
    if np.any(d > radius * (1 + 1e-12)):
        raise fail("amplitude", "a path rho(t) on the wafer", f"max distance {d.max():.4f} m "
                   f"from the centre > radius {radius} m")
    if wafer is not None and not np.all(wafer.contains(xy)):
        raise fail("rho(t)", "points on the wafer", "points outside")
    return xy


def feedback_controller(model: ModalModel, sensor_xy: np.ndarray, Ts: float, *,
                        bandwidth_hz: float = 100.0, lowpass_hz: float = 500.0,
                        notch_modes: int = 2) -> control.StateSpace:
    """Rigid-body decoupled PD feedback with low-pass, discretised (Tustin); paper Sec. 5.2.

    The 4 local sensors are mapped to heave/pitch/roll by the pseudo-inverse of
    their rigid-body shapes (exactly ``1, x - x_c, y - y_c``); each DOF gets a
    lead-lag PD with crossover ``bandwidth_hz`` (modal mass from ``R_rig``) and
    a 2nd-order low-pass at ``lowpass_hz``; forces are mapped back through
    ``R_rig^+``. Notches at the first ``notch_modes`` flexible modes of the
    model keep the loop stable on the truth (its 2nd flexible mode is close to
    collocated and otherwise destabilised). Input: the error ``y_pred - y``
    (m); output: forces (N).

    Parameters
    ----------
    model : ModalModel
        Design model (its rigid rows and shapes).
    sensor_xy : array_like
        Local sensor coordinates.
    Ts : float
        Sample time.
    bandwidth_hz, lowpass_hz : float
        Crossover and low-pass frequencies.
    notch_modes : int
        Number of flexible modes notched.

    Returns
    -------
    control.StateSpace
        Discrete controller (4 inputs, ``n_u`` outputs).
    """
    nr = model.n_rigid
    sel = np.linalg.norm(model.sensor_xy[None] - np.asarray(sensor_xy)[:, None], axis=2
                         ).argmin(axis=1)
    Lr = model.L_hat[sel, :nr]
    Rr = model.R[:nr]
    wc = 2 * np.pi * bandwidth_hz
    # plant per rigid DOF after decoupling: 1/s^2 (unit modal mass in our scaling)
    wz, wp = wc / 3.0, wc * 3.0
    k = wc ** 2 / 3.0  # |k (1 + jwc/wz)/(1 + jwc/wp)| / wc^2 = 1 at crossover
    wl = 2 * np.pi * lowpass_hz
    # product of small state-space factors (a high-order tf is ill-conditioned)
    c = tf_ss([k / wz, k], [1 / wp, 1.0])
    c = c * tf_ss([wl ** 2], [1.0, 1.4 * wl, wl ** 2])
    for wn in model.omega[nr:nr + notch_modes]:
        c = c * tf_ss([1.0, 0.04 * wn, wn ** 2], [1.0, 1.0 * wn, wn ** 2])
    cd = make_ss(*bilinear_c2d(*ss_data(c), scale=2.0 / Ts), Ts)
    blk = control.append(*([cd] * nr))
    a, b, cc, d = ss_data(blk)
    Tin = np.linalg.pinv(Lr)  # sensors -> rigid coordinates
    Tout = np.linalg.pinv(Rr)  # rigid modal forces -> actuators
    return make_ss(a, b @ Tin, Tout @ cc, Tout @ d @ Tin, Ts)


@dataclass(frozen=True)
class SimulationResult:
    """Time histories of one closed-loop run on the truth.

    Attributes
    ----------
    t : numpy.ndarray
        Time (s).
    r : numpy.ndarray
        Reference ``r_z`` (m).
    u : numpy.ndarray, shape (n, n_u)
        Total actuator forces (N).
    e_local : numpy.ndarray, shape (n, 4)
        Local sensor errors ``r_z - y_i`` (m), paper Fig. 11.
    e_z : numpy.ndarray
        Error at the point of interest ``r_z - z(rho(t), t)`` (m), Fig. 12.
    rms_wafer : numpy.ndarray
        Spatial RMS of ``r_z - z(rho, t)`` over the wafer at each time (m).
    rho : numpy.ndarray, shape (n, 2)
        Point of interest (m).
    mode_contrib : numpy.ndarray, shape (n, n_modes)
        ``L_i(rho(t)) eta_i(t)`` of the truth's modes (m).
    metrics : dict
        ``peak_ez``, ``rms_ez``, ``peak_local``, ``rms_local``, ``rms_wafer``
        (time-RMS of the wafer RMS), ``peak_wafer_rms`` (its peak over time),
        ``peak_wafer`` (peak over wafer and time), ``peak_force`` (SI units).
    """

    t: np.ndarray
    r: np.ndarray
    u: np.ndarray
    e_local: np.ndarray
    e_z: np.ndarray
    rms_wafer: np.ndarray
    rho: np.ndarray
    mode_contrib: np.ndarray
    metrics: dict = field(default_factory=dict)


def simulate(design: FeedforwardDesign, stage: WaferStage, reference: Reference,
             rho: np.ndarray, *, feedback: control.StateSpace | None = None,
             predictor: ModalModel | None = None, n_wafer: int = 24,
             actuator_xy: np.ndarray | None = None,
             sensor_xy: np.ndarray | None = None) -> SimulationResult:
    """Closed-loop simulation of the truth with feedforward and feedback (Sec. 5.2).

    Parameters
    ----------
    design : FeedforwardDesign
        The feedforward (run as its cascade ``Q -> M`` by :meth:`~FeedforwardDesign.apply`).
    stage : WaferStage
        The truth (all its modes are simulated).
    reference : Reference
        ``r_z``.
    rho : array_like, shape (n, 2)
        Point of interest at every sample.
    feedback : control.StateSpace, optional
        Feedback from ``y_pred - y`` (4 local sensors) to forces; ``None``: open loop.
    predictor : ModalModel or control.StateSpace, optional
        Model predicting the local outputs from the feedforward forces (the design
        model on the local sensors, or :func:`local_predictor`, which adds the
        identified upper residual); required with ``feedback``.
    n_wafer : int
        Quadrature order for the spatial RMS over the wafer.
    actuator_xy, sensor_xy : array_like, optional
        Control actuators and local sensors (default: the stage's local layout).

    Returns
    -------
    SimulationResult

    Raises
    ------
    InputError
        On mismatched lengths, or a preview longer than the simulated horizon.
    """
    Ts = design.Ts
    n = reference.r.size
    rho = as_array("rho", rho, shape=(n, 2))
    if design.tau >= n:
        raise fail("tau", f"a preview shorter than the simulated horizon ({n} samples)",
                   design.tau)
    if not np.isclose(reference.Ts, Ts):
        raise fail("reference.Ts", f"the design's sample time {Ts}", reference.Ts)
    u_ff = design.apply(reference.r)
    truth = stage.truth_model(
        sensor_xy=stage.local_sensor_xy if sensor_xy is None else sensor_xy,
        actuator_xy=stage.local_actuator_xy if actuator_xy is None else actuator_xy)
    Gt = truth.discretize(Ts, outputs="modal")
    At, Bt = np.asarray(Gt.A), np.asarray(Gt.B)
    nm = truth.n_modes
    ns = truth.n_outputs
    Cy = np.hstack([truth.L_hat, np.zeros((ns, nm))])
    if feedback is not None:
        if predictor is None:
            raise fail("predictor", "the design model on the local sensors", None)
        pred = predictor.discretize(Ts) if isinstance(predictor, ModalModel) else predictor
        if pred.dt in (0, None) or not np.isclose(float(pred.dt), Ts):
            raise fail("predictor", f"a ModalModel or a discrete system with dt = {Ts}",
                       f"dt = {pred.dt}")
        y_pred = dlsim(pred, u_ff)
        ak, bk, ck, dk = ss_data(feedback)
        # closed loop: x+ = At x + Bt (u_ff + u_fb), u_fb = K(y_pred - Cy x)
        nx, nk = At.shape[0], ak.shape[0]
        A = np.block([[At - Bt @ dk @ Cy, Bt @ ck], [-bk @ Cy, ak]])
        B = np.block([[Bt, Bt @ dk], [np.zeros((nk, Bt.shape[1])), bk]])
        C = np.block([[np.eye(nx), np.zeros((nx, nk))], [-dk @ Cy, ck]])
        D = np.block([[np.zeros((nx, Bt.shape[1] + ns))], [np.zeros_like(dk), dk]])
        srad = spectral_bound(A, True)
        if srad >= 1.0:
            raise fail("feedback", "a feedback that stabilises the truth",
                       f"closed-loop spectral radius {srad:.6f}")
        out = dlsim(make_ss(A, B, C, D, Ts), np.hstack([u_ff, y_pred]))
        x, u_fb = out[:, :nx], out[:, nx:]
        u = u_ff + u_fb
    else:
        x = dlsim(make_ss(At, Bt, np.eye(At.shape[0]), np.zeros((At.shape[0], Bt.shape[1])),
                          Ts), u_ff)
        u = u_ff
    eta = x[:, :nm]
    r = reference.r
    e_local = r[:, None] - eta @ truth.L_hat.T
    L_rho = stage.truth_shapes(rho)  # (n, nm), one point per sample
    contrib = L_rho * eta
    e_z = r - contrib.sum(axis=1)
    pts, w = stage.wafer.quadrature("gauss", n_wafer)
    Lw = stage.truth_shapes(pts)
    ew = r[:, None] - eta @ Lw.T
    rms_w = np.sqrt((ew ** 2) @ w / w.sum())
    metrics = {"peak_ez": float(np.max(np.abs(e_z))), "rms_ez": float(np.sqrt(np.mean(e_z ** 2))),
               "peak_local": float(np.max(np.abs(e_local))),
               "rms_local": float(np.sqrt(np.mean(e_local ** 2))),
               "rms_wafer": float(np.sqrt(np.mean(rms_w ** 2))),
               "peak_wafer_rms": float(np.max(rms_w)),
               "peak_wafer": float(np.max(np.abs(ew))), "peak_force": float(np.max(np.abs(u)))}
    return SimulationResult(reference.t, r, u, e_local, e_z, rms_w, rho, contrib, metrics)


def local_predictor(fit: Any, Ts: float, *, outputs: Any = range(4),
                    inputs: Any = range(4)) -> control.StateSpace:
    """Discrete predictor of the local outputs: identified modes plus upper residual.

    The fitted model's modes (eqs. 2, 4) and the upper residual of
    :func:`spatial_hinf.fit_modal` (a constant matrix and damped pseudo-modes
    above the band) on the chosen channels, all ZOH-discretised. The residual
    captures the quasi-static compliance of the modes the design model leaves
    out; without it the feedback would react to that compliance during the move.

    Parameters
    ----------
    fit : ModalFit
        The identification result.
    Ts : float
        Sample time.
    outputs, inputs : sequence of int
        Channels (default: the 4 local sensors and the 4 control actuators).

    Returns
    -------
    control.StateSpace
    """
    out, inp = list(outputs), list(inputs)
    G = fit.model.select(inputs=inp, outputs=out).discretize(Ts)
    parts = [G]
    for (fu, zu), Au in zip(fit.upper_modes, fit.upper_residues, strict=True):
        wu = 2 * np.pi * fu
        m = ModalModel([wu] * len(inp), np.eye(len(inp)), Au[np.ix_(out, inp)],
                       zeta=[zu] * len(inp))
        parts.append(m.discretize(Ts))
    sys = parts[0]
    for p in parts[1:]:
        sys = sys + p
    a, b, c, d = ss_data(sys)
    if fit.residual is not None:
        d = d + fit.residual[np.ix_(out, inp)]
    return make_ss(a, b, c, d, Ts)


def physical_floor(stage: WaferStage, reference: Reference, rho: np.ndarray, *,
                   n_wafer: int = 24, actuator_xy: np.ndarray | None = None) -> dict[str, Any]:
    """Quasi-static reference of ``e_z`` (DESIGN.md section 9) -- not a floor.

    A quasi-static estimate of what the best affine cancellation of the
    accelerating deflection leaves; the designs' dynamics can do better (the
    global design does at some seeds and noise levels) and the true limits are
    :func:`performance_limit`. Kept as a reference number.

    While the stage accelerates at ``a(t)``, the actuator forces must supply the
    rigid-body accelerations ``R_rig u = [a; 0; 0]``; the remaining freedom is the
    null space of ``R_rig`` (the twist combination of the 4 forces). Quasi-
    statically each flexible mode deflects by ``R_i u / omega_i^2``. The best any
    feedforward can do is choose that freedom and a rigid-body offset (affine
    shape) to minimise the deflection over the wafer in L2 -- the deflection's
    wafer mean and tilt are cancelled, its shape is not. The floor is that
    residual deflection times ``a(t)`` along ``rho(t)``.

    Parameters
    ----------
    stage : WaferStage
        The truth.
    reference : Reference
        Its acceleration drives the deflection.
    rho : array_like, shape (n, 2)
        Point of interest.
    n_wafer : int
        Quadrature order over the wafer.
    actuator_xy : array_like, optional
        Control actuators (default: the stage's 4 local ones).

    Returns
    -------
    dict
        ``peak_ez`` (quasi-static peak error, m), ``e_z`` (time history) and
        ``shape`` (residual deflection per unit acceleration at ``rho``).
    """
    truth = stage.truth_model(
        sensor_xy=stage.local_sensor_xy,
        actuator_xy=stage.local_actuator_xy if actuator_xy is None else actuator_xy)
    nr = truth.n_rigid
    Rr, Rf = truth.R[:nr], truth.R[nr:]
    wf2 = truth.omega[nr:] ** 2
    u0 = np.linalg.pinv(Rr) @ np.r_[1.0, np.zeros(nr - 1)]
    Nul = sla.null_space(Rr)
    pts, w = stage.wafer.quadrature("gauss", n_wafer)
    Lw = stage.truth_shapes(pts)[:, nr:]
    # deflection per unit acceleration: d(rho) = L_f (R_f (u0 + Nul alpha)) / w^2 - affine c
    d0 = Lw @ (Rf @ u0 / wf2)
    Dn = Lw @ ((Rf @ Nul) / wf2[:, None])
    Aff = np.column_stack([np.ones(len(pts)), pts - stage.center])
    Mx = np.hstack([Dn, -Aff])
    sw = np.sqrt(w)
    coef = np.linalg.lstsq(Mx * sw[:, None], -d0 * sw, rcond=None)[0]
    alpha, c = coef[:Nul.shape[1]], coef[Nul.shape[1]:]
    Lr = stage.truth_shapes(rho)[:, nr:]
    aff_r = np.column_stack([np.ones(len(rho)), rho - stage.center])
    shape = Lr @ (Rf @ (u0 + Nul @ alpha) / wf2) - aff_r @ c
    e = reference.a * shape
    return {"peak_ez": float(np.max(np.abs(e))), "e_z": e, "shape": shape}




@dataclass(frozen=True)
class RigidBodyFeedforward:
    """Classical local feedforward: rigid-body mass feedforward through ``R_rig^+``.

    ``u(k) = R_rig^+ [a_z(k); 0; 0]``, ``a_z`` the reference acceleration (a
    central second difference of ``r_z``): the industrial baseline that makes
    the local sensors follow the rigid-body motion and ignores the flexible
    modes (paper Sec. 1, "traditional approach").

    Parameters
    ----------
    model : ModalModel
        Design model (its rigid-body input rows).
    Ts : float
        Sample time.
    tau : int
        Preview in samples the move needs (the second difference looks one
        sample ahead).
    """

    model: ModalModel
    Ts: float
    tau: int = 1

    def apply(self, r: np.ndarray) -> np.ndarray:
        """Actuator forces for the reference ``r_z(k Ts)`` (paper eq. 2, rigid rows).

        Parameters
        ----------
        r : array_like, shape (n,)

        Returns
        -------
        numpy.ndarray, shape (n, n_u)
        """
        r = as_array("r", r, ndim=1)
        # ZOH of a double integrator: the force held over [k, k+1) that moves the
        # position from r(k) to r(k+1) exactly is the second difference centred
        # at k + 1/2 -- use r(k+1) - 2 r(k) + r(k-1) shifted by one sample.
        rp = np.concatenate([r, np.full(2, r[-1])])
        rm = np.concatenate([[r[0]], r])
        acc = (rp[1:r.size + 1] - 2 * r + rm[:r.size]) / self.Ts ** 2
        nr = self.model.n_rigid
        target = np.zeros((r.size, nr))
        target[:, 0] = acc
        return target @ np.linalg.pinv(self.model.R[:nr]).T


def control_layout(stage: WaferStage, n_actuators: int = 4) -> dict[str, Any]:
    """A control layout of 4, 6 or 8 actuators with as many local sensors (paper Fig. 2).

    The first ``n_actuators`` identification actuators (the 4 corner actuators,
    then the extra ones in order); sensors: the 4 corner sensors, then for each
    extra actuator the nearest unused identification sensor (nearly collocated,
    so the rigid-body feedback sees every actuator).

    Parameters
    ----------
    stage : WaferStage
    n_actuators : {4, 6, 8}

    Returns
    -------
    dict
        ``inputs``, ``outputs`` (indices into the identification layout),
        ``actuator_xy``, ``sensor_xy``.

    Raises
    ------
    InputError
        On another number of actuators.
    """
    if n_actuators not in (4, 6, 8):
        raise fail("n_actuators", "4, 6 or 8", repr(n_actuators))
    a_xy = stage.ident_actuator_xy[:n_actuators]
    s_all = stage.ident_sensor_xy
    outputs = [0, 1, 2, 3]
    for xy in a_xy[4:]:
        d = np.linalg.norm(s_all - xy, axis=1)
        d[outputs] = np.inf
        outputs.append(int(d.argmin()))
    return {"inputs": list(range(n_actuators)), "outputs": outputs, "actuator_xy": a_xy,
            "sensor_xy": s_all[outputs]}


#: Default bound on every actuator's force for the trajectory-aware design (N).
TRAJECTORY_FORCE_LIMIT = 20.0


def _layout_study(ws: WaferStage, fit: Any, shapes: Any, ref: Reference, rho: np.ndarray,
                  n_actuators: int, progress: Any) -> dict[str, Any]:
    """Designs (global, local, trajectory-aware), their runs on the truth and the limits."""
    from .feedforward import design_global_feedforward, design_local_feedforward

    lay = control_layout(ws, n_actuators)
    model = fit.model.select(inputs=lay["inputs"])
    glob = design_global_feedforward(model, shapes, ws.wafer, Ts=ref.Ts)
    loc = design_local_feedforward(model, lay["sensor_xy"], Ts=ref.Ts)
    fb = feedback_controller(model, lay["sensor_xy"], ref.Ts)
    pred = local_predictor(fit, ref.Ts, outputs=lay["outputs"], inputs=lay["inputs"])
    kw = {"feedback": fb, "predictor": pred, "actuator_xy": lay["actuator_xy"],
          "sensor_xy": lay["sensor_xy"]}
    sims = {name: simulate(d, ws, ref, rho, **kw) for name, d in (("global", glob), ("local", loc))}
    return layout_beyond(ws, fit, shapes, ref, rho, lay, kw,
                         {"global": glob, "local": loc, "sims": sims}, progress)


def layout_beyond(ws: WaferStage, fit: Any, shapes: Any, ref: Reference, rho: np.ndarray,
                  lay: dict[str, Any], kw: dict[str, Any], st: dict[str, Any],
                  progress: Any) -> dict[str, Any]:
    """The trajectory-aware design, its run on the truth, the limits and the diagnosis.

    Completes a layout's study ``st`` (its global and local designs and their runs) for
    the layout ``lay`` (``inputs``, ``outputs``, ``actuator_xy``, ``sensor_xy``) with the
    simulation keywords ``kw``; the paper's Sec. 5.2 setting, beyond the paper.

    Parameters
    ----------
    ws : WaferStage
        The truth (a benchmark-like plate).
    fit : ModalFit
        The identification.
    shapes : ModeShapes
        The completed mode shapes.
    ref : Reference
        The move.
    rho : numpy.ndarray
        The point of interest's path.
    lay, kw : dict
        Layout and the keywords of :func:`simulate`.
    st : dict
        ``global``, ``local`` and ``sims`` of the layout (extended in place).
    progress : callable
        Progress lines.

    Returns
    -------
    dict
        ``st`` with ``layout``, ``trajectory``, its run, ``limits`` and ``diagnosis``.
    """
    from .limits import CRITERIA
    from .spatial import Rectangle
    from .trajectory import design_trajectory_feedforward, upper_residual_field

    n_actuators = len(lay["inputs"])
    model = fit.model.select(inputs=lay["inputs"])
    res = upper_residual_field(fit, lay["inputs"], domain=Rectangle(0.0, 0.0, ws.lx, ws.ly))
    progress(f"   {n_actuators} actuators: trajectory-aware design (convex program on the "
             "identified model)")
    traj = design_trajectory_feedforward(model, shapes, ref, rho, domain=ws.wafer, residual=res,
                                         force_limit=TRAJECTORY_FORCE_LIMIT)
    st["sims"]["trajectory"] = simulate(traj, ws, ref, rho, **kw)
    # the limits need the move and its settling only: a window is a relaxation
    horizon = ref.t[np.flatnonzero(ref.v)[-1]] + 0.01
    progress(f"   {n_actuators} actuators: performance limits on the truth "
             f"(first {horizon * 1e3:.0f} ms)")
    limits = {c: performance_limit(ws, ref, rho, criterion=c, actuator_xy=lay["actuator_xy"],
                                   sensor_xy=lay["sensor_xy"], horizon=horizon)
              for c in CRITERIA}
    st.update({"layout": lay, "trajectory": traj, "limits": limits,
               "diagnosis": _trajectory_diagnosis(ws, model, shapes, ref, rho, lay, kw)})
    return st


def _trajectory_diagnosis(ws: WaferStage, model: ModalModel, shapes: Any, ref: Reference,
                          rho: np.ndarray, lay: dict[str, Any], kw: dict[str, Any]) -> dict:
    """What limits the trajectory-aware design: the same program on better models.

    ``exact_model``: the truth's first ``n_m`` modes with their exact shapes and the
    exact quasi-static compliance of the remaining modes, run open loop (a perfect
    model leaves the feedback nothing to correct) -- what the program reaches
    without model error. ``exact_residual``: the identified modes with the
    truth's exact quasi-static remainder in place of the identified upper
    residual, in the loop -- whether the upper residual or the identified modes
    limit it.
    """
    from .trajectory import design_trajectory_feedforward

    nm = model.n_modes
    truth = ws.truth_model(sensor_xy=lay["sensor_xy"], actuator_xy=lay["actuator_xy"])
    # quasi-static remainder sum_{i >= n_m} L_i(rho) R_i / omega_i^2 of the omitted modes
    comp = truth.R[nm:] / truth.omega[nm:, None] ** 2

    def remainder(xy: np.ndarray) -> np.ndarray:
        return ws.truth_shapes(xy)[:, nm:] @ comp

    exact = ModalModel(truth.omega[:nm], truth.R[:nm], truth.L_hat[:, :nm],
                       D_m=truth.damping_matrix[:nm, :nm], n_rigid=truth.n_rigid)
    out = {}
    for name, mdl, shp, loop in (
            ("exact_model", exact, lambda xy: ws.truth_shapes(xy, nm), False),
            ("exact_residual", model, shapes, True)):
        d = design_trajectory_feedforward(mdl, shp, ref, rho, domain=ws.wafer, residual=remainder,
                                          force_limit=TRAJECTORY_FORCE_LIMIT)
        sim = simulate(d, ws, ref, rho, **(kw if loop else {
            "actuator_xy": lay["actuator_xy"], "sensor_xy": lay["sensor_xy"]}))
        out[name] = {"peak_ez": sim.metrics["peak_ez"], "rms_wafer": sim.metrics["rms_wafer"],
                     "peak_force": sim.metrics["peak_force"], "closed_loop": loop}
    return out


_DESIGN_KEYS = ("peak_ez", "rms_ez", "peak_local", "rms_wafer", "peak_wafer_rms", "peak_force")


def layout_metrics(st: dict[str, Any]) -> dict[str, Any]:
    """The metrics of one layout (:func:`layout_beyond`'s study): every design's figures
    and the three limits (paper Sec. 5.2 figures, beyond the paper).

    Parameters
    ----------
    st : dict
        A layout's study.

    Returns
    -------
    dict
        Per design its figures; ``limit_*``, ``limits``, ``trajectory_design``,
        ``trajectory_diagnosis``, ``gamma_global`` and ``certificate_global``.
    """
    m: dict[str, Any] = {name: {k: s.metrics[k] for k in _DESIGN_KEYS}
                         for name, s in st["sims"].items()}
    for c, lim in st["limits"].items():
        m[f"limit_{c}"] = lim.value
    m["limits"] = {c: {"value": lim.value, "dual_value": lim.dual_value,
                       "achieved": lim.achieved, "residual": lim.residual,
                       "peak_force": float(np.abs(lim.u).max()), "status": lim.status,
                       "solve_time_s": lim.solve_time}
                   for c, lim in st["limits"].items()}
    tr = st["trajectory"]
    m["trajectory_design"] = {"status": tr.status, "solve_time_s": tr.solve_time,
                              "force_limit": tr.force_limit, "peak_force": tr.peak_force,
                              "predicted_peak_ez": tr.predicted_peak_ez,
                              "check_residual": tr.check_residual}
    m["ratio_trajectory_global_peak_ez"] = (m["trajectory"]["peak_ez"]
                                            / m["global"]["peak_ez"])
    m["trajectory_diagnosis"] = st["diagnosis"]
    m["gamma_global"] = st["global"].gamma
    # a returned design is certified (else CertificateError): closed loop stable and
    # the independently recomputed norm within the claimed bound
    cert = st["global"].certificate
    m["certificate_global"] = {"stable": bool(cert.stable), "norm": float(cert.norm),
                               "gamma_claimed": float(cert.gamma_claimed)}
    return m


def run_study(*, seed: int = 0, noise: float = 0.01, out: Any = None, json_metrics: bool = True,
              progress: Any = print, figures: bool = True, actuators: int = 4,
              compare_actuators: tuple[int, ...] = ()) -> dict[str, Any]:
    """The full wafer-stage study of paper Sec. 5, end to end, with its limits.

    Noisy FRF of the identification layout -> :func:`spatial_hinf.fit_modal`
    (step I1) -> :func:`spatial_hinf.complete_shapes` (I2) -> spatial Gram and
    factor over the wafer (eq. 6, Lemma 1) -> global preview feedforward
    (eq. 9), the local baseline and the trajectory-aware design
    (:func:`spatial_hinf.trajectory.design_trajectory_feedforward`) ->
    closed-loop simulations on the truth -> the performance limits of the
    layout (:func:`performance_limit`), the quasi-static reference, figures
    and a Markdown report.

    Parameters
    ----------
    seed : int
        Noise seed of the FRF measurement.
    noise : float
        Relative FRF noise level.
    out : path-like, optional
        Output directory for figures, ``report.md`` and ``metrics.json``.
    json_metrics : bool
        Write ``metrics.json``.
    progress : callable
        Receives one line per stage.
    figures : bool
        Draw the figures (needs matplotlib).
    actuators : {4, 6, 8}
        Control actuators of the main study (:func:`control_layout`; 4 is the
        paper's layout).
    compare_actuators : tuple of int
        Layouts of the over-actuation comparison (e.g. ``(4, 6, 8)``): designs
        and limits for each, a table and a figure. Empty: none.

    Returns
    -------
    dict
        The metrics (``global``, ``local``, ``trajectory``, ``ratio_peak_ez``,
        ``limit_peak_ez``, ``limit_peak_wafer_rms``, ``limit_rms_wafer``,
        ``quasi_static_ratio``, ...).
    """
    import json
    import time as _time
    from pathlib import Path

    from .identification import fit_modal
    from .shapes import complete_shapes
    from .spatial import Rectangle

    t0 = _time.perf_counter()
    ws = WaferStage()
    progress(f"1/6 measuring the FRF of the identification layout (noise {noise:g}, seed {seed})")
    frf = ws.measure_frf(noise=noise, seed=seed)
    progress("2/6 identifying the modal model (structured least squares, step I1)")
    fit = fit_modal(frf, n_flex=6)
    progress("3/6 completing the mode shapes over the stage (step I2)")
    shapes = complete_shapes(fit.model, domain=Rectangle(0.0, 0.0, ws.lx, ws.ly))
    progress(f"4/6 designing global (eq. 9), local and trajectory-aware feedforward "
             f"({actuators} actuators)")
    ref = point_to_point(Ts=1e-4)
    rho = point_of_interest(ref.t, ws.wafer_center, ws.wafer_radius)
    main = _layout_study(ws, fit, shapes, ref, rho, actuators, progress)
    glob, sims = main["global"], main["sims"]
    progress("5/6 simulated all three on the truth (all modes) with 100 Hz feedback")
    floor = physical_floor(ws, ref, rho, actuator_xy=main["layout"]["actuator_xy"])
    nr = ws.truth_model().n_rigid
    budget = {name: {f"mode_{i + 1}": float(np.max(np.abs(s.mode_contrib[:, i])))
                     for i in range(nr, nr + 6)} for name, s in sims.items()}
    metrics: dict[str, Any] = layout_metrics(main)
    metrics["ratio_peak_ez"] = sims["global"].metrics["peak_ez"] / sims["local"].metrics["peak_ez"]
    metrics["ratio_rms_wafer"] = (sims["global"].metrics["rms_wafer"]
                                  / sims["local"].metrics["rms_wafer"])
    metrics["quasi_static_peak_ez"] = floor["peak_ez"]
    metrics["quasi_static_ratio"] = floor["peak_ez"] / sims["local"].metrics["peak_ez"]
    metrics["dc_error_global"] = glob.dc_error
    metrics["identification_error"] = float(fit.error)
    metrics["error_budget_peak_m"] = budget
    metrics["seed"], metrics["noise"], metrics["actuators"] = seed, noise, actuators
    layouts = {actuators: main}
    if compare_actuators:
        progress(f"   over-actuation: layouts {', '.join(map(str, compare_actuators))}")
        for n_a in compare_actuators:
            if n_a not in layouts:
                layouts[n_a] = _layout_study(ws, fit, shapes, ref, rho, n_a, progress)
        metrics["overactuation"] = {str(n_a): layout_metrics(layouts[n_a])
                                    for n_a in compare_actuators}
    metrics["wall_time_s"] = _time.perf_counter() - t0
    if out is not None:
        outdir = Path(out)
        outdir.mkdir(parents=True, exist_ok=True)
        progress(f"6/6 writing figures, report and metrics to {outdir}")
        if figures:
            _figures(outdir, ws, frf, fit, shapes, sims, floor, main["limits"])
            if compare_actuators:
                _figure_overactuation(outdir, metrics["overactuation"])
        write_report(outdir / "report.md", metrics, fit, glob)
        if json_metrics:
            (outdir / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def _figures(outdir: Any, ws: WaferStage, frf: Any, fit: Any, shapes: Any,
             sims: dict[str, SimulationResult], floor: dict[str, Any],
             limits: dict[str, Any]) -> None:
    from .plotting import COLORS, require_matplotlib

    plt = require_matplotlib()
    # Fig. 8: measured vs fitted FRF
    H = fit.model.frf(frf.freq)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for o, i in ((0, 0), (10, 2), (20, 5)):
        ax.loglog(frf.freq, np.abs(frf.H[:, o, i]), color=COLORS["measured"], lw=1)
        ax.loglog(frf.freq, np.abs(H[:, o, i]), lw=1, label=f"model y{o + 1}/u{i + 1}")
    ax.set(xlabel="frequency [Hz]", ylabel="|H| [m/N]", title="Measured (grey) vs fitted FRF")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(outdir / "fig08_frf_fit.png", dpi=110)
    plt.close(fig)
    # Fig. 9: completed mode shapes
    xs = np.linspace(0.0, ws.lx, 60)
    ys = np.linspace(0.0, ws.ly, 48)
    XX, YY = np.meshgrid(xs, ys)
    L = shapes(np.column_stack([XX.ravel(), YY.ravel()]))
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    th = np.linspace(0, 2 * np.pi, 200)
    for ax, j in zip(axs, (4, 8), strict=True):
        cs = ax.pcolormesh(XX, YY, L[:, j].reshape(XX.shape), shading="auto", cmap="RdBu_r")
        ax.plot(ws.wafer_center[0] + ws.wafer_radius * np.cos(th),
                ws.wafer_center[1] + ws.wafer_radius * np.sin(th), "k--", lw=1)
        ax.plot(*ws.ident_sensor_xy.T, "k.", ms=4)
        ax.set(xlabel="x [m]", ylabel="y [m]", title=f"flexible mode {j - 2} (completed)",
               aspect="equal")
        fig.colorbar(cs, ax=ax, label="shape [-]")
    fig.tight_layout()
    fig.savefig(outdir / "fig09_mode_shapes.png", dpi=110)
    plt.close(fig)
    s0 = next(iter(sims.values()))
    figure_reference(outdir, s0)
    # Fig. 11: local errors; Fig. 12: e_z
    fig, axs = plt.subplots(2, 2, sharex=True, figsize=(10, 5.5))
    for k, ax in enumerate(axs.ravel()):
        for name, s in sims.items():
            ax.plot(s.t, s.e_local[:, k] * 1e9, color=COLORS[name], lw=1, label=name)
        ax.set(ylabel=f"e at y{k + 1} [nm]")
        ax.grid(alpha=0.3)
    axs[0, 0].legend()
    for ax in axs[1]:
        ax.set_xlabel("time [s]")
    fig.suptitle("Errors at the local sensors (paper Fig. 11)")
    fig.tight_layout()
    fig.savefig(outdir / "fig11_local_errors.png", dpi=110)
    plt.close(fig)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    for name, s in sims.items():
        a1.plot(s.t, s.e_z * 1e9, color=COLORS[name], lw=1, label=name)
        a2.plot(s.t, s.rms_wafer * 1e9, color=COLORS[name], lw=1, label=name)
    a1.plot(s0.t, floor["e_z"] * 1e9, "k:", lw=1, label="quasi-static reference")
    for lim, ax, y in ((limits["peak_ez"], a1, limits["peak_ez"].e_z),
                       (limits["peak_wafer_rms"], a2, limits["peak_wafer_rms"].rms_wafer)):
        ax.plot(s0.t[:y.size], y * 1e9, "k-", lw=1.5,
                label=f"limit ({lim.criterion}: {lim.value:.2e} m)")
    a1.set(ylabel="e_z(rho(t)) [nm]", title="Error at the point of interest (paper Fig. 12)")
    a2.set(xlabel="time [s]", ylabel="wafer RMS error [nm]")
    a1.legend(fontsize=8)
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "fig12_ez.png", dpi=110)
    plt.close(fig)


def _figure_overactuation(outdir: Any, over: dict[str, Any]) -> None:
    """Peak e_z and peak wafer RMS of every design and the limits against the actuator count."""
    from .plotting import COLORS, require_matplotlib

    plt = require_matplotlib()
    ns = [int(k) for k in over]
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, lim in ((axs[0], "peak_ez", "limit_peak_ez"),
                         (axs[1], "peak_wafer_rms", "limit_peak_wafer_rms")):
        for name in ("local", "global", "trajectory"):
            ax.semilogy(ns, [over[str(n)][name][key] for n in ns], "o-", color=COLORS[name],
                        label=name)
        # a zero limit (the point held exactly) is drawn at the axis floor
        vals = np.array([over[str(n)][lim] for n in ns])
        ax.semilogy(ns, np.maximum(vals, 1e-12), "ks--",
                    label="limit (any forces)" + ("; 0 drawn at 1e-12 m" if np.any(vals < 1e-12)
                                                  else ""))
        ax.set(xlabel="control actuators", xticks=ns, ylabel=f"{key} [m]")
        ax.grid(True, which="both", alpha=0.3)
    axs[0].set_title("peak |e_z| at the point of interest")
    axs[1].set_title("peak over time of the wafer RMS error")
    axs[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "fig13_overactuation.png", dpi=110)
    plt.close(fig)


def figure_reference(outdir: Any, sim: Any) -> None:
    """Write ``fig10_reference.png``: the move ``r_z`` and the point of interest's path
    ``rho(t)`` of a simulation (paper Fig. 10).

    Parameters
    ----------
    outdir : pathlib.Path
        Output directory.
    sim : Simulation
        Any run of the study (they share the reference and the path).
    """
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    a1.plot(sim.t, sim.r * 1e3, "k")
    a1.set(ylabel="r_z [mm]", title="Reference and point of interest (Fig. 10)")
    a2.plot(sim.t, sim.rho[:, 0], label="x")
    a2.plot(sim.t, sim.rho[:, 1], label="y")
    a2.set(xlabel="time [s]", ylabel="rho [m]")
    a2.legend()
    fig.tight_layout()
    fig.savefig(outdir / "fig10_reference.png", dpi=110)
    plt.close(fig)


def write_report(path: Any, metrics: dict[str, Any], fit: Any, glob: FeedforwardDesign) -> None:
    """Write the study's Markdown report (paper Sec. 5.2, Figs. 11-12 in numbers).

    Parameters
    ----------
    path : pathlib.Path
        The report file.
    metrics : dict
        The study's metrics (:func:`run_study`; without the trajectory-aware design and the
        limits, as a configured study of another stage gives them, only the global/local
        table and the error budget are written).
    fit : ModalFit
        The identification (kept for the caller's signature).
    glob : FeedforwardDesign
        The global design.
    """
    full = "trajectory" in metrics and "limits" in metrics
    names = ("global", "local", "trajectory") if full else ("global", "local")
    g, lo = metrics["global"], metrics["local"]
    lim = ({"peak_ez": metrics["limit_peak_ez"], "peak_wafer_rms": metrics["limit_peak_wafer_rms"],
            "rms_wafer": metrics["limit_rms_wafer"]} if full else {})
    actuators = metrics.get("actuators", 4)
    lines = [
        "# Wafer-stage study (de Rozario et al., IFAC 2017, Sec. 5)", "",
        f"Noise {metrics['noise']:g}, seed {metrics['seed']}, {actuators} control "
        f"actuators; identification relative FRF error {metrics['identification_error']:.4f}.",
        f"Global design: gamma = {glob.gamma:.6g} (certified), DC error {glob.dc_error:.2e}, "
        f"method {glob.method}, tau = {glob.tau}.", "",
        "| metric [m] | " + " | ".join(names) + " | limit (any forces) | global/local |",
        "|---" * (len(names) + 3) + "|",
    ]
    for k in ("peak_ez", "rms_ez", "peak_local", "rms_wafer", "peak_wafer_rms", "peak_force"):
        if not all(k in metrics[n] for n in names):
            continue
        row = " | ".join(f"{metrics[n][k]:.3e}" for n in names)
        lim_k = f"{lim[k]:.3e}" if k in lim else "-"
        lines.append(f"| {k} | {row} | {lim_k} | {g[k] / lo[k]:.3f} |")
    if not full:
        lines += ["", f"Peak e_z ratio global/local: **{metrics['ratio_peak_ez']:.3f}**; "
                  f"quasi-static reference/local: {metrics['quasi_static_ratio']:.3f}.", "",
                  "Error budget (peak contribution of each flexible mode along rho(t), m):", "",
                  "| mode | global | local |", "|---|---|---|"]
        budget = metrics["error_budget_peak_m"]
        for k in budget["global"]:
            lines.append(f"| {k} | " + " | ".join(f"{budget[n][k]:.3e}" for n in names) + " |")
        path.write_text("\n".join(lines) + "\n")
        return
    td = metrics["trajectory_design"]
    dg = metrics["trajectory_diagnosis"]
    lines += ["", "peak_force in N. Limits: the best any force sequence reaches on the truth "
              "(all modes, non-causal, reference and rho(t) known), each a convex program "
              "over the move and 10 ms of settling -- a relaxation of the full horizon, so a lower "
              "bound of every design's figure:", "",
              "| limit | value [m] | dual bound [m] | simulated [m] | peak force [N] | "
              "solve [s] | status |", "|---|---|---|---|---|---|---|"]
    for c, d in metrics["limits"].items():
        lines.append(f"| {c} | {d['value']:.3e} | {d['dual_value']:.3e} | {d['achieved']:.3e} | "
                     f"{d['peak_force']:.1f} | {d['solve_time_s']:.1f} | {d['status']} |")
    lines += ["", f"Peak e_z ratio global/local: **{metrics['ratio_peak_ez']:.3f}**; "
              f"trajectory-aware/global: **{metrics['ratio_trajectory_global_peak_ez']:.3f}**; "
              f"quasi-static reference/local: {metrics['quasi_static_ratio']:.3f} (a quasi-static "
              "estimate, not a floor: the limits above are the floors).", "",
              f"Trajectory-aware design: convex program on the identified model (its modes, "
              f"completed shapes and upper residual), status {td['status']}, solved in "
              f"{td['solve_time_s']:.1f} s, peak force {td['peak_force']:.1f} N "
              f"(bound {td['force_limit']:.0f} N), predicted peak e_z "
              f"{td['predicted_peak_ez']:.2e} m, reproduced by an independent simulation "
              f"through the model to {td['check_residual']:.1e} m. On the truth it reaches "
              f"{metrics['trajectory']['peak_ez']:.2e} m. What limits it -- the same program "
              "on better models: on the truth's first modes with their exact shapes and the "
              "exact quasi-static remainder of the others (open loop) "
              f"{dg['exact_model']['peak_ez']:.2e} m; on the identified modes with that exact "
              f"remainder instead of the identified upper residual (in the loop) "
              f"{dg['exact_residual']['peak_ez']:.2e} m. "
              + ("So the identified modes' error, not the upper residual or the force bound, "
                 f"sets the gap (the {td['force_limit']:.0f} N bound is "
                 + ("active" if td['peak_force'] >= 0.999 * td['force_limit'] else "not active")
                 + ")." if dg['exact_residual']['peak_ez']
                 > 0.5 * metrics['trajectory']['peak_ez'] else
                 "So the identified upper residual sets much of the gap."), "",
              "Error budget (peak contribution of each flexible mode along rho(t), m):", "",
              "| mode | " + " | ".join(names) + " |", "|---|---|---|---|"]
    budget = metrics["error_budget_peak_m"]
    for k in budget["global"]:
        lines.append(f"| {k} | " + " | ".join(f"{budget[n][k]:.3e}" for n in names) + " |")
    if "overactuation" in metrics:
        lines += ["", "## Over-actuation", "",
                  "| actuators | gamma global | peak e_z local | global | trajectory | limit | "
                  "peak wafer RMS local | global | trajectory | limit |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for n_a, m in metrics["overactuation"].items():
            lines.append(
                f"| {n_a} | {m['gamma_global']:.3g} | "
                + " | ".join(f"{m[n]['peak_ez']:.3e}" for n in ("local", "global", "trajectory"))
                + f" | {m['limit_peak_ez']:.2e} | "
                + " | ".join(f"{m[n]['peak_wafer_rms']:.3e}"
                             for n in ("local", "global", "trajectory"))
                + f" | {m['limit_peak_wafer_rms']:.3e} |")
        lines += ["", "Figure: fig13_overactuation.png."]
    lines += ["", "Local design: the paper's local H-infinity feedforward (L_bar at the local "
              "sensors, W_e = I); its square control path is minimum phase, so its optimum is "
              "exact inversion (gamma = 0 to rounding)."]
    path.write_text("\n".join(lines) + "\n")

# the limits live in their own module (they import simulate); re-exported here
from .limits import ForceSequence, PerformanceLimit, performance_limit  # noqa: E402
