"""The one verified gamma search shared by every level-test strategy.

A level test (a Riccati solver at level ``g``) answers with a controller or with a
rejection. The search never trusts an acceptance: a level counts as achieved only when
the controller built there is *certified* on the original plant (closed loop stable,
independent norm ``<= g (1 + cert_tol)``; docs "How hinfsyn works"). So:

* every certified controller is a candidate and ``hi`` is the smallest certified norm
  (an upper bound on the optimum);
* a level rejected by the algebraic test (no stabilising Riccati solution, not
  semidefinite, coupling violated) is a lower bound on the optimum: ``lo``;
* a level whose test passes but whose controller does not certify proves nothing either
  way; the bisection treats it as too low (so it keeps searching where certificates hold)
  but it is not a lower bound;
* a certified norm below a level that failed proves that level feasible: its failure was
  numerical (a test on the edge of its rounding), so it is neither a lower bound nor the
  bisection's lower end, which is the largest failed level below the smallest certified
  norm.

Levels are bisected geometrically from a bracket that does not depend on ``gamma_tol``,
and the next level depends only on earlier outcomes, so a smaller ``gamma_tol`` evaluates
a sequence that *extends* the larger one's: it can never return a worse controller.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["LevelOutcome", "SearchResult", "verified_search"]

#: Factor by which the bracket grows (or shrinks) until a level is certified (rejected).
BRACKET_FACTOR = 4.0
#: Bound on the levels spent on the bracket in each direction (4^12 = 1.7e7).
MAX_BRACKET = 12
#: Relative slack of "achieved": a certified norm is an upper bound up to ``2 rtol =
#: 2e-9`` above the closed loop's norm (:func:`~spatial_hinf.synthesis.norms.hinf_norm`),
#: and the norm of a central controller built at a level near the optimum tends to that
#: level, so a norm within this accuracy of ``g`` demonstrates ``g``.
ACHIEVED_RTOL = 1e-8


@dataclass(frozen=True)
class LevelOutcome:
    """What one level gave: the controller (or ``None``), its certified norm (``inf``
    unless its closed loop is certified; the level is achieved when ``norm <= g`` to
    the accuracy :data:`ACHIEVED_RTOL` of the norm),
    whether the algebraic test rejected the level, and why."""

    controller: Any
    norm: float
    rejected: bool
    reason: str = ""


@dataclass(frozen=True)
class SearchResult:
    """Best certified controller, its norm, the justified lower bound, the levels, and
    every level the algebraic test rejected (the floor included)."""

    controller: Any
    norm: float
    lower: float | None
    levels: int
    reasons: tuple[str, ...]
    rejected: tuple[float, ...] = ()


def verified_search(evaluate: Callable[[float], LevelOutcome], g0: float, *, tol: float,
                    max_levels: int, floor: float = 0.0,
                    first: float | None = None,
                    achieved_rtol: float = ACHIEVED_RTOL) -> SearchResult | None:
    """Smallest certified level by geometric bisection (bounded), or ``None``.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(g) -> LevelOutcome``; ``norm`` is the controller's certified norm
        (``inf`` if it has none); any finite one is a candidate, and the level counts as
        achieved when ``norm <= g (1 + achieved_rtol)``.
    g0 : float
        First level; multiplied by :data:`BRACKET_FACTOR` until one certifies.
    tol : float
        Stop when ``hi <= lo (1 + tol)``.
    max_levels : int
        Bound on the number of evaluations.
    floor : float
        A level known to be infeasible (e.g. the ``D11`` bound): the search starts with
        ``lo = floor`` when it is positive.
    first : float, optional
        A level tried before the bracket, typically ``floor (1 + tol)``: when it is
        achieved the bracket is skipped (and with ``first <= floor (1 + tol)`` the search
        has converged); when it is not, it is the bisection's lower end.
    achieved_rtol : float
        Relative accuracy of the norm (:data:`ACHIEVED_RTOL`); 0 where the controllers are
        central for another problem than the one their norm is measured on (then their
        norm is not tied to the level).
    """
    best: list[Any] = [np.inf, None]
    base = floor if floor > 0 else 0.0
    failed: list[float] = []  # levels not achieved
    rejected: list[float] = [floor] if floor > 0 else []  # algebraic rejections
    reasons: list[str] = []
    count = 0

    def run(g: float) -> bool:
        """Evaluate ``g``; True when its controller is certified with a norm at most ``g``
        (the level is achieved; a larger certified norm makes the controller a
        candidate, but does not demonstrate the level)."""
        nonlocal count
        count += 1
        out = evaluate(g)
        if out.reason:
            reasons.append(f"{g:.8g}: {out.reason}")
        if out.controller is not None and out.norm < best[0]:
            best[:] = [out.norm, out.controller]
        if out.rejected:
            rejected.append(g)
        achieved = bool(out.norm <= g * (1.0 + achieved_rtol))
        if not achieved:
            failed.append(g)
        return achieved

    def lo() -> float:
        """The bisection's lower end: the largest failed level below the best norm."""
        return max([f for f in failed if f < best[0]], default=base)

    g = float(g0)
    first_achieved = first is not None and run(float(first))
    for _ in range(0 if first_achieved else MAX_BRACKET):
        if count >= max_levels or run(g):
            break
        g *= BRACKET_FACTOR
    if best[1] is None:
        return None
    if lo() <= 0.0:
        g = best[0]
        for _ in range(MAX_BRACKET):
            if count >= max_levels:
                break
            g /= BRACKET_FACTOR
            if not run(g):
                break
    while count < max_levels:
        low = lo()
        if not (low > 0.0 and best[0] > low * (1.0 + tol)):
            break
        run(float(np.sqrt(low * best[0])))
    below = [g for g in rejected if g <= best[0]]
    lower = max(below) if below else None
    return SearchResult(best[1], float(best[0]), lower, count, tuple(reasons),
                        tuple(rejected))
