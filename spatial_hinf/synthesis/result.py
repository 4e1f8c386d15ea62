"""Immutable results of :func:`~spatial_hinf.synthesis.hinfsyn` and their certificates."""

from __future__ import annotations

from dataclasses import dataclass, field

import control

__all__ = ["Attempt", "Certificate", "HinfResult", "MAX_POLE_RATIO", "format_attempts"]

#: Default largest closed-loop to plant pole-modulus ratio a continuous-time certificate
#: accepts (:attr:`SynthesisOptions.max_pole_ratio`): the loop's norm is evaluated with a
#: relative rounding of about 1e-16 times that ratio, 1e-6 at the default.
MAX_POLE_RATIO = 1e10


@dataclass(frozen=True)
class Certificate:
    """Independent verification of a controller (docs "How hinfsyn works").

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
        ``max_pole_ratio`` the loop is too stiff for its norm to be evaluated to the
        certificate's accuracy in double precision (relative rounding ~ 1e-16 times the
        ratio), and the certificate fails. ``None`` for discrete loops.
    note : str
        Why no closed loop could be formed (ill-posed interconnection), else empty.
    max_pole_ratio : float
        The stiffness limit this certificate was judged with.
    floor : float
        A recomputed norm at most this is certified whatever the claim: the loop's norm is
        rounding noise there (:data:`~spatial_hinf.synthesis.certificate.ROUNDING_LEVEL`
        times the plant's size), and so is any claim.

    References
    ----------
    N. A. Bruinsma and M. Steinbuch, Systems & Control Letters 14 (1990) 287-293 (the
    independent norm); the certificate view of results as in cvxpy's solver tests.
    """

    spectral_bound: float
    stable: bool
    norm: float
    gamma_claimed: float
    tol: float
    lmi_residual: float | None = None
    pole_ratio: float | None = None
    note: str = ""
    max_pole_ratio: float = MAX_POLE_RATIO
    floor: float = 0.0

    @property
    def evaluable(self) -> bool:
        """True unless the closed loop is too stiff to evaluate (``pole_ratio``)."""
        return self.pole_ratio is None or bool(self.pole_ratio <= self.max_pole_ratio)

    @property
    def ok(self) -> bool:
        """True when the closed loop is stable, evaluable and the norm bound holds."""
        return bool(self.stable and self.evaluable
                    and self.norm <= max(self.gamma_claimed * (1.0 + self.tol), self.floor))

    def describe(self) -> str:
        """One line: certified, or which test failed."""
        if self.note:
            return self.note
        if not self.stable:
            return f"closed loop unstable (spectral bound {self.spectral_bound:.6g})"
        if not self.evaluable:
            return (f"closed loop too stiff to evaluate (pole ratio {self.pole_ratio:.3g} > "
                    f"{self.max_pole_ratio:g})")
        if not self.ok:
            return (f"recomputed norm {self.norm:.8g} above the claimed {self.gamma_claimed:.8g}"
                    f" (tol {self.tol:g})")
        return f"certified {self.norm:.8g}"


@dataclass(frozen=True)
class Attempt:
    """One strategy tried by :func:`~spatial_hinf.synthesis.hinfsyn`.

    Attributes
    ----------
    strategy : str
        Name in the strategy table.
    reductions : tuple of str
        The chain of reductions the solver saw (in order).
    gamma_claimed : float or None
        The level the solver claimed for its best controller (original units).
    gamma_certified : float or None
        Its recomputed, certified norm (``None`` if none certified).
    gamma_lower : float or None
        The lower bound this attempt justifies.
    status : str
        The solver's status, or the exception's class when the attempt raised.
    message : str
        Why the attempt was rejected, or what it certified.
    levels : int
        Levels (level-test strategies) or solver iterations (LMI).
    seconds : float
        Wall time of the attempt.

    References
    ----------
    One record per solve, as ``Display='on'`` of MATLAB's ``hinfsyn`` prints per gamma
    level; a strategy's chain of reductions in the style of cvxpy's reduction chains.
    """

    strategy: str
    reductions: tuple[str, ...]
    gamma_claimed: float | None
    gamma_certified: float | None
    gamma_lower: float | None
    status: str
    message: str
    levels: int
    seconds: float


def format_attempts(attempts: tuple[Attempt, ...]) -> str:
    """The attempts as a fixed-width table (one line each)."""
    head = (f"{'strategy':<22} {'claimed':>12} {'certified':>12} {'lower':>12} "
            f"{'status':<22} {'levels':>6} {'s':>7}  reductions / message")
    rows = [head, "-" * len(head)]

    def num(x: float | None) -> str:
        return f"{x:12.8g}" if x is not None else f"{'-':>12}"

    for a in attempts:
        rows.append(f"{a.strategy:<22} {num(a.gamma_claimed)} {num(a.gamma_certified)} "
                    f"{num(a.gamma_lower)} {a.status:<22} {a.levels:6d} {a.seconds:7.2f}  "
                    f"{' > '.join(a.reductions)}" + (f" | {a.message}" if a.message else ""))
    return "\n".join(rows)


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
        The lower bound on the optimal gamma the method justifies (Riccati: the largest
        level its algebraic test rejected on an exactly reduced problem; LMI: the
        elimination-LMI optimum, a bound up to the SDP solver's accuracy), never above
        ``gamma``; ``None`` where there is none (regularised problems).
    closed_loop : control.StateSpace
        ``F_l(P, K)`` from ``w`` to ``z``.
    method : str
        ``"lmi"`` or ``"riccati"``.
    solver : str or None
        cvxpy solver name (LMI) or ``None``.
    status : str
        ``"converged"``: ``gamma <= gamma_lower (1 + gamma_tol)``, optimal to the
        tolerance. ``"feasible"``: certified, but no lower bound proves it within
        ``gamma_tol`` of the optimum (the gap is ``gamma / gamma_lower - 1`` when
        ``gamma_lower`` is given).
    iterations : int
        Solver iterations (LMI) or gamma levels tested (Riccati).
    wall_time : float
        Seconds spent in :func:`hinfsyn`.
    certificate : Certificate
        The independent verification.
    attempts : tuple of Attempt
        Every strategy tried, in order (:meth:`report` prints them).
    strategy : str
        The strategy whose controller was returned.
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
    attempts: tuple[Attempt, ...] = field(default=())
    strategy: str = ""

    def report(self) -> str:
        """The result and its attempts as text (what ``Display='on'`` prints elsewhere)."""
        low = f"{self.gamma_lower:.8g}" if self.gamma_lower is not None else "none"
        return (f"hinfsyn ({self.method}): gamma {self.gamma:.8g}, lower bound {low}, "
                f"status {self.status}, strategy {self.strategy}, "
                f"{self.wall_time:.2f} s\n" + format_attempts(self.attempts))
