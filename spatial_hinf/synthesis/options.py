"""``SynthesisOptions``: every tolerance, limit and budget of :func:`hinfsyn`, named.

Each field says what it bounds and why its default is what it is. Options are frozen;
change them with :func:`dataclasses.replace` or by keyword to :func:`hinfsyn`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .._validate import fail

__all__ = ["SynthesisOptions"]


@dataclass(frozen=True)
class SynthesisOptions:
    """Options of :func:`~spatial_hinf.synthesis.hinfsyn` (all validated on construction).

    Attributes
    ----------
    method : {"lmi", "riccati"}
        Which rows of the strategy table run (:data:`.strategies.STRATEGIES`).
    solver : str
        cvxpy SDP solver of the LMI strategies.
    gamma_tol : float
        Relative optimality tolerance: the search stops, with status ``"converged"``, once
        the best certified norm is within ``gamma_tol`` of a justified lower bound. Also
        the back-off of the LMI controller reconstruction.
    cert_tol : float
        Relative slack of the certificate's check of a strategy's claim,
        ``norm <= claimed (1 + cert_tol)``. The returned gamma is always the recomputed norm
        on the original plant, never the claim; the check catches solvers whose claim is
        wrong. Its default, 1e-4, is the accuracy to which the norm of a stiff loop (poles
        from 1e-10 to 1e4 of the sampling rate, as integral action at 10 kHz gives) can be
        evaluated on two exactly equivalent realisations in double precision.
    regularisation : float
        First relative ``eps`` of the regularised Riccati strategy for singular problems
        (``z`` augmented by ``eps u``, ``y`` by ``eps w``): the regularised optimum exceeds
        the true one by O(eps) while the central controller's gain grows like 1/eps, so
        ``eps`` is decreased geometrically from here, and the best certified controller of
        the whole range is kept.
    regularisation_steps : int
        Number of ``eps`` values of that decrease (factor ``10^-1/2`` each: the default 13
        spans 1e-2 to 1e-8, the range in which ``eps`` is above rounding and the central
        controller's ``1/eps`` gain still evaluates).
    domain : {"auto", "continuous", "discrete"}
        Domain in which LMIs are posed for discrete plants (``"auto"``: continuous
        through the exact bilinear map first, then discrete); for continuous plants
        ``"continuous"`` excludes the Tustin strategies.
    structure : {"auto", "general"}
        ``"auto"`` lets disturbance-feedforward plants (``D21`` invertible,
        ``A - B1 D21^{-1} C2`` stable) use the one-Lyapunov-matrix strategies.
    max_levels : int
        Bound on the gamma levels one verified search evaluates (a geometric bisection
        needs ``log2(log(hi/lo)/gamma_tol)``: 14 for a bracket of 4 at 1e-4, 21 at 1e-6).
    max_attempts : int
        Bound on the strategies tried per call.
    time_budget : float
        Seconds after which no further strategy and no further SDP is started; Clarabel
        stops a running SDP then (its ``time_limit``), and a strategy keeps the best
        controller it verified before. A Riccati search finishes its level (each takes
        milliseconds).
    psd_rtol : float
        A computed Riccati solution counts as positive semidefinite when its smallest
        eigenvalue is above ``-psd_rtol`` times its scale (the larger of its norm and the
        natural scale ``||Q|| / ||A||`` of its equation): rounding of a backward-stable
        solver is ``O(eps cond)``, far below 1e-8 on well-scaled plants.
    lmi_bound_rtol : float
        The lower bound an LMI strategy justifies is its elimination optimum times
        ``1 - lmi_bound_rtol``: the SDP solver's optimum carries its stopping tolerances
        (relative gap 1e-8 on the scaled problem) and the strictness margin of the
        inequalities, up to about 1e-5 relative on plants whose (R, S) spread 1e4.
    max_pole_ratio : float
        Largest closed-loop to plant pole-modulus ratio a continuous certificate accepts:
        the loop's norm is evaluated with relative rounding ~ 1e-16 times that ratio.

    Raises
    ------
    InputError
        A field outside its range (the message names it).

    References
    ----------
    The options mirror MATLAB's ``hinfsynOptions`` (``RelTol``, ``Regularize``, ``Display``)
    and the bounded bisection of Glover & Doyle (1988).
    """

    method: str = "lmi"
    solver: str = "CLARABEL"
    gamma_tol: float = 1e-4
    cert_tol: float = 1e-4
    regularisation: float = 1e-2
    regularisation_steps: int = 13
    domain: str = "auto"
    structure: str = "auto"
    max_levels: int = 60
    max_attempts: int = 8
    time_budget: float = 600.0
    psd_rtol: float = 1e-8
    lmi_bound_rtol: float = 1e-5
    max_pole_ratio: float = 1e10

    def __post_init__(self) -> None:
        if not isinstance(self.method, str) or self.method.lower() not in ("lmi", "riccati"):
            raise fail("method", "one of ['lmi', 'riccati']", repr(self.method))
        object.__setattr__(self, "method", self.method.lower())
        for name, lo, hi in (("gamma_tol", 0.0, 1.0), ("regularisation", 0.0, 1.0),
                             ("psd_rtol", 0.0, 1.0), ("lmi_bound_rtol", 0.0, 1.0)):
            _check_real(name, getattr(self, name), lo, hi)
        _check_real("cert_tol", self.cert_tol, 0.0, 1.0)
        _check_real("time_budget", self.time_budget, 0.0, np.inf)
        _check_real("max_pole_ratio", self.max_pole_ratio, 1.0, np.inf)
        for name in ("regularisation_steps", "max_levels", "max_attempts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise fail(name, "a positive integer", repr(v))
        if self.domain not in ("auto", "discrete", "continuous"):
            raise fail("domain", "'auto', 'discrete' or 'continuous'", repr(self.domain))
        if self.structure not in ("auto", "general"):
            raise fail("structure", "'auto' or 'general'", repr(self.structure))

    @property
    def certificate_tol(self) -> float:
        """The certificate's relative slack (:attr:`cert_tol`)."""
        return float(self.cert_tol)

    @classmethod
    def build(cls, options: SynthesisOptions | None, **kw: Any) -> SynthesisOptions:
        """``options`` (or the defaults) with the keywords that are not ``None`` applied."""
        if options is not None and not isinstance(options, cls):
            raise fail("options", "a SynthesisOptions or None", type(options).__name__)
        base = {f.name: getattr(options, f.name) for f in fields(cls)} if options else {}
        base.update({k: v for k, v in kw.items() if v is not None})
        return cls(**base)


def _check_real(name: str, value: Any, lo: float, hi: float) -> None:
    """``lo < value < hi`` (``hi`` may be ``inf``), a finite real number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise fail(name, "a real number", repr(value))
    v = float(value)
    if not np.isfinite(v) or not lo < v < hi:
        raise fail(name, f"a finite number in ({lo:g}, {hi:g})", repr(value))
