"""Immutable results of :func:`~spatial_hinf.synthesis.hinfsyn` and their certificates."""

from __future__ import annotations

from dataclasses import dataclass

import control

__all__ = ["Certificate", "HinfResult", "MAX_POLE_RATIO"]

#: Largest closed-loop to plant pole-modulus ratio a continuous-time certificate accepts.
#: Measured: certified designs on seeded random plants reach 4e8; a Riccati controller
#: from the Tustin image of a D12 = 0 plant had a pole at -6e15 (ratio 2e15), and its
#: loop's "norm" came out 8.33 from the Hamiltonian, 8.66 from a dense sweep of the
#: realisation and 10.15 from the frequency responses of plant and controller.
MAX_POLE_RATIO = 1e10


@dataclass(frozen=True)
class Certificate:
    """Independent verification of a controller (DESIGN section 8).

    Attributes
    ----------
    spectral_bound : float
        Spectral radius (discrete) or spectral abscissa (continuous) of the closed loop.
    stable : bool
        ``spectral_bound < 1`` (discrete) or ``< 0`` (continuous).
    norm : float
        Closed-loop H-infinity norm recomputed by :func:`~spatial_hinf.synthesis.hinf_norm`.
    gamma_claimed : float
        The bound the synthesis method claimed.
    tol : float
        Relative tolerance of the check ``norm <= gamma_claimed (1 + tol)``.
    lmi_residual : float or None
        Minimum eigenvalue margin of the controller bounded-real LMI (LMI method only;
        positive means strictly feasible).
    pole_ratio : float or None
        Continuous time: the closed loop's largest pole modulus over the plant's. Above
        :data:`MAX_POLE_RATIO` the loop is too stiff for its norm to be evaluated to the
        certificate's accuracy in double precision (relative rounding ~ 1e-16 times the
        ratio), and the certificate fails. ``None`` for discrete loops.
    """

    spectral_bound: float
    stable: bool
    norm: float
    gamma_claimed: float
    tol: float
    lmi_residual: float | None = None
    pole_ratio: float | None = None

    @property
    def evaluable(self) -> bool:
        """True unless the closed loop is too stiff to evaluate (``pole_ratio``)."""
        return self.pole_ratio is None or bool(self.pole_ratio <= MAX_POLE_RATIO)

    @property
    def ok(self) -> bool:
        """True when the closed loop is stable, evaluable and the norm bound holds."""
        return bool(self.stable and self.evaluable
                    and self.norm <= self.gamma_claimed * (1.0 + self.tol))


@dataclass(frozen=True)
class HinfResult:
    """A certified H-infinity controller (the solution of paper eq. 7 for a plant as eq. 9).

    Attributes
    ----------
    K : control.StateSpace
        Controller ``u = K y`` with the plant's ``dt``.
    gamma : float
        Certified achieved norm ``||F_l(P, K)||_inf`` (independently recomputed).
    gamma_lower : float or None
        Lower bound on the optimal gamma where the method provides one (Riccati: the
        largest rejected level; LMI: the elimination-LMI optimum, a bound only up to the
        solver's accuracy -- measured above the lower of the two methods' certified norms
        on 27 of 95 seeded random plants, by up to 5e-5; Riccati: on 1 of 153, by
        3.4e-6), else ``None`` (and never above ``gamma``). Riccati
        designs on the Tustin image of a singular continuous plant carry none: the image
        keeps P12's zero at infinity, on the unit circle, where rejections are unreliable.
    closed_loop : control.StateSpace
        ``F_l(P, K)`` from ``w`` to ``z``.
    method : str
        ``"lmi"`` or ``"riccati"``.
    solver : str or None
        cvxpy solver name (LMI) or ``None``.
    status : str
        ``"optimal"``, ``"optimal_inaccurate"`` (LMI), ``"converged"`` or
        ``"converged_regularised"`` (Riccati).
    iterations : int
        Solver iterations (LMI) or gamma levels tested (Riccati).
    wall_time : float
        Seconds spent in :func:`hinfsyn`.
    certificate : Certificate
        The independent verification.
    """

    K: control.StateSpace
    gamma: float
    gamma_lower: float | None
    closed_loop: control.StateSpace
    method: str
    solver: str | None
    status: str
    iterations: int
    wall_time: float
    certificate: Certificate
