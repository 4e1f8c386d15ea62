"""Trajectory-aware feedforward: forces for a known move and point-of-interest path (issue 16).

In lithography the reference ``r_z(t)`` and the exposure path ``rho(t)`` are
known before the move. :func:`design_trajectory_feedforward` computes the force
sequence minimising the peak error at the *moving* point of interest predicted
by the identified model -- its modes and completed shapes, never the truth --
as the linear program of :mod:`spatial_hinf.limits` (same scaling), with what
that model lacks added where it is known:

* the identified **upper residual** (:func:`upper_residual_field`): the
  quasi-static compliance of the modes above the band, ``D_res + sum_u A_u /
  omega_u^2`` of :func:`spatial_hinf.fit_modal` on the identification sensors,
  completed over the stage like a mode shape; it enters the predicted error as
  ``-D(rho(k)) u(k)``;
* a **wafer term**: ``wafer_weight * mean_k RMS_wafer(k)^2`` beside the point
  term, so the forces do not buy a perfect point with deflection elsewhere;
* a **force-rate** penalty ``force_rate * mean_k ||u(k+1) - u(k)||^2`` (forces in
  units of the move's rigid-body force) against excitation above the modelled
  band, and a hard bound ``|u| <= force_limit``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from ._validate import as_array, check_positive, fail
from .limits import ForceProgram, ForceSequence
from .lti import dlsim
from .modal import ModalModel

__all__ = ["TrajectoryFeedforward", "design_trajectory_feedforward", "upper_residual_field"]


@dataclass(frozen=True)
class TrajectoryFeedforward(ForceSequence):
    """A force sequence for one known reference and path, with what was solved (Sec. 5.2).

    Run it like any design: :func:`spatial_hinf.simulation.simulate` calls
    :meth:`apply`, which returns the stored forces ``u``.

    Attributes
    ----------
    u : numpy.ndarray, shape (n, n_u)
        Feedforward forces (N).
    Ts : float
        Sample time.
    tau : int
        0: the forces are aligned with the reference (the preview is in the program).
    status : str
        Clarabel's status.
    solve_time : float
        Seconds in the solver.
    objective : float
        The program's optimum (scaled units).
    predicted_peak_ez : float
        Peak ``|e_z|`` the design model predicts (m).
    predicted_rms_wafer : float
        Time-RMS of the wafer RMS the design model predicts (m).
    check_residual : float
        ``max_k |e_z,program - e_z,model simulation|`` (m): the forces simulated
        independently through the design model's ZOH (``ModalModel.discretize``),
        its shapes and the residual field reproduce the program's claim.
    force_limit : float
        The bound on every actuator's force (N).
    peak_force : float
        ``max |u|`` (N), at most ``force_limit``.
    settings : dict
        The options that produced the design.
    """

    status: str = ""
    solve_time: float = 0.0
    objective: float = float("nan")
    predicted_peak_ez: float = float("nan")
    predicted_rms_wafer: float = float("nan")
    check_residual: float = float("nan")
    force_limit: float = float("inf")
    peak_force: float = float("nan")
    settings: dict = field(default_factory=dict)


def upper_residual_field(fit: Any, inputs: Any = range(4), *, domain: Any = None) -> Any:
    """The identified upper residual's quasi-static compliance as a field on the stage (eq. 3).

    ``D(rho) = D_res(rho) + sum_u A_u(rho) / omega_u^2`` (m/N): the static part of
    the upper residual of :func:`spatial_hinf.fit_modal` on the identification
    sensors, each actuator's column completed over the stage by
    :func:`spatial_hinf.complete_shapes` (no rigid part).

    Parameters
    ----------
    fit : ModalFit
        The identification result (with a residual).
    inputs : sequence of int
        The control actuators (columns).
    domain : Rectangle, optional
        The stage surface (as for the mode shapes).

    Returns
    -------
    ModeShapes
        Callable ``xy -> (n_points, n_inputs)``.

    Raises
    ------
    InputError
        If the fit has no upper residual.
    """
    from .shapes import complete_shapes

    if getattr(fit, "residual", None) is None:
        raise fail("fit", "a ModalFit with an upper residual", "residual None")
    cols = list(inputs)
    D = np.array(fit.residual, dtype=float)
    for (fu, _zu), Au in zip(fit.upper_modes, fit.upper_residues, strict=True):
        D = D + Au / (2 * np.pi * fu) ** 2
    data = SimpleNamespace(L_hat=D[:, cols], sensor_xy=fit.model.sensor_xy, n_rigid=0)
    return complete_shapes(data, domain=domain)


def design_trajectory_feedforward(model: ModalModel, shapes: Any, reference: Any,
                                  rho: np.ndarray, *, force_limit: float = 50.0,
                                  domain: Any, residual: Any = None,
                                  wafer_weight: float = 1e-3, force_rate: float = 0.0,
                                  n_wafer: int = 24, tol: float = 1e-6) -> TrajectoryFeedforward:
    """Forces for a known reference and point-of-interest path by convex optimisation.

    The move and path of paper Sec. 5.2 (Fig. 10), known in advance.

    Minimises ``max_k |e_z(rho(k), k)| + wafer_weight * mean_k RMS_wafer(k)^2 +
    force_rate * mean_k ||Delta u(k)||^2`` (lengths in nm, forces in units of the
    move's rigid-body force) on the design model, subject to ``|u| <= force_limit``
    (see the module docstring for the robustness terms).

    Parameters
    ----------
    model : ModalModel
        Design model on the control actuators (e.g. the identified one), rigid
        modes first with the library's affine shapes.
    shapes : callable
        ``L(rho)`` of the model's modes (a :class:`ModeShapes`).
    reference : Reference
        ``r_z`` and its sample time.
    rho : array_like, shape (n, 2)
        Point of interest at every sample.
    force_limit : float
        Bound on every actuator's force (N).
    domain : Disc
        The wafer (for the wafer term and the reported wafer RMS).
    residual : callable, optional
        Quasi-static compliance field ``D(rho)`` (``(n_points, n_u)``, m/N), e.g.
        :func:`upper_residual_field`.
    wafer_weight, force_rate : float
        Weights of the wafer and force-rate terms (non-negative). Without a wafer
        term the point-only program has a large optimal face (every force
        sequence that keeps the point still) and the solver's choice on it may
        deflect the rest of the wafer freely; the default ``1e-3`` (per nm^2)
        selects the face's wafer-quietest point at a negligible cost in ``e_z``.
    n_wafer : int
        Gauss order of the wafer quadrature.
    tol : float
        Solver tolerance.

    Returns
    -------
    TrajectoryFeedforward

    Raises
    ------
    InputError
        On mismatched lengths, negative weights or a non-positive force limit.
    SolverError
        If the program is not solved (e.g. a force limit below the move's need).
    """
    n = reference.r.size
    rho = as_array("rho", rho, shape=(n, 2))
    force_limit = check_positive("force_limit", force_limit)
    wafer_weight = check_positive("wafer_weight", wafer_weight, strict=False)
    force_rate = check_positive("force_rate", force_rate, strict=False)
    if not isinstance(model, ModalModel):
        raise fail("model", "a ModalModel", type(model).__name__)
    L_rho = as_array("shapes(rho)", shapes(rho), shape=(n, model.n_modes))
    pts, w = domain.quadrature("gauss", n_wafer)
    Lw = as_array("shapes(wafer)", shapes(pts), shape=(len(pts), model.n_modes))
    static = None
    if residual is not None:
        static = as_array("residual(rho)", residual(rho), shape=(n, model.n_inputs))
    t0 = time.perf_counter()
    prog = ForceProgram(model, L_rho, Lw, w, np.asarray(reference.r, float), float(reference.Ts),
                    static_rho=static)
    sol = prog.solve(peak_ez=1.0, rms_wafer=wafer_weight, force_rate=force_rate,
                     force_limit=force_limit, tol=tol)
    u = prog.u_of(sol["x"])
    ez, rw = prog.outputs(sol["x"])
    # independent check: the forces through the model's own ZOH, shapes and residual
    G = model.discretize(reference.Ts, outputs="modal")
    eta = dlsim(G, u)
    ez_sim = reference.r - np.sum(L_rho * eta, axis=1)
    if static is not None:
        ez_sim = ez_sim - np.sum(static * u, axis=1)
    settings = {"force_limit": force_limit, "wafer_weight": wafer_weight,
                "force_rate": force_rate, "residual": residual is not None,
                "n_wafer": int(n_wafer), "tol": tol, "iterations": sol["iterations"],
                "wall_time": time.perf_counter() - t0}
    return TrajectoryFeedforward(
        u, float(reference.Ts), 0, status=sol["status"], solve_time=sol["time"],
        objective=sol["obj"], predicted_peak_ez=float(np.abs(ez).max()),
        predicted_rms_wafer=float(np.sqrt(np.mean(rw ** 2))),
        check_residual=float(np.max(np.abs(ez - ez_sim))), force_limit=force_limit,
        peak_force=float(np.abs(u).max()), settings=settings)
