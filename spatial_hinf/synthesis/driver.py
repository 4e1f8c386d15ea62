"""``hinfsyn``: validate, check existence, run the strategy table, return a certified result.

The mathematics lives elsewhere: :mod:`.reductions` (exact changes of problem),
:mod:`.riccati` and :mod:`.lmi` (the solvers), :mod:`.search` (the verified gamma
search), :mod:`.certificate` (the one certificate) and :mod:`.strategies` (which chain
of reductions and which solver, in which order).
"""

from __future__ import annotations

import time
from dataclasses import replace

import control

from ..errors import CertificateError, InfeasibleError, SolverError
from ..lti import validate_plant
from .assumptions import infeasibility_hint
from .lmi import check_solver
from .options import SynthesisOptions
from .result import HinfResult, format_attempts
from .strategies import run_table

__all__ = ["hinfsyn"]


def hinfsyn(
    P: control.StateSpace,
    nmeas: int,
    ncon: int,
    *,
    method: str | None = None,
    solver: str | None = None,
    gamma_tol: float | None = None,
    regularisation: float | None = None,
    domain: str | None = None,
    structure: str | None = None,
    options: SynthesisOptions | None = None,
) -> HinfResult:
    """H-infinity synthesis with an independently certified result.

    Minimises ``||F_l(P, K)||_inf`` over internally stabilising ``K`` (``u = K y``; the
    last ``ncon`` inputs of ``P`` are controls, its last ``nmeas`` outputs measurements).
    This is the synthesis step of de Rozario et al. (IFAC 2017), applied to the preview
    plant of their eq. (9) to minimise the spatial norm of eq. (7).

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant, continuous (``dt = 0``) or discrete (``dt = Ts``).
    nmeas, ncon : int
        Number of measurements and controls (``1 <= . < number of outputs/inputs``).
    method : {"lmi", "riccati"}, optional
        ``"lmi"`` (default): bounded-real-lemma LMIs (Gahinet & Apkarian 1994) solved with
        cvxpy, gamma minimised directly. ``"riccati"``: Glover & Doyle (1988) two-Riccati
        tests (continuous) or the discrete full-information/full-control tests, inside the
        verified gamma search of :mod:`spatial_hinf.synthesis.search`.
    solver, gamma_tol, regularisation, domain, structure : optional
        Shortcuts for the fields of :class:`SynthesisOptions` of the same names (they
        override ``options``); see there for meanings and defaults.
    options : SynthesisOptions, optional
        Every tolerance, limit and budget, named (defaults: ``SynthesisOptions()``).

    How it works (docs page "How hinfsyn works"): the strategies of the table
    :data:`~spatial_hinf.synthesis.strategies.STRATEGIES` for ``method`` that apply to
    the plant run in order; each is a chain of exact reductions (``D22`` removal, the
    bilinear or Tustin map, state balancing, loop-shifting normalisation, ``z`` scaling,
    Gramian coordinates) ending in one solver; each answer is certified on ``P`` itself;
    the loop stops when the best certified norm is within ``gamma_tol`` of a justified
    lower bound (status ``"converged"``) or when the table or the budget is exhausted
    (status ``"feasible"``).

    Returns
    -------
    HinfResult
        Controller with the plant's ``dt``, certified gamma, closed loop, certificate.

    Raises
    ------
    InputError
        Bad plant, ``nmeas``, ``ncon``, ``method``, ``solver`` or ``gamma_tol``.
    InfeasibleError
        No stabilising controller exists (the message points at the failing PBH test).
    SolverError
        Every applicable strategy failed numerically (``.attempts`` says how).
    CertificateError
        Strategies answered, but no controller passed independent verification
        (``.attempts`` holds each rejection).

    References
    ----------
    P. Gahinet and P. Apkarian, Int. J. Robust Nonlinear Control 4 (1994) 421-448.
    K. Glover and J. C. Doyle, Systems & Control Letters 11 (1988) 167-172.
    N. A. Bruinsma and M. Steinbuch, Systems & Control Letters 14 (1990) 287-293 (the
    norm used for the certificate).
    E. de Rozario et al., "Global feedforward control of spatio-temporal mechanical
    systems", IFAC 2017, eqs. (7), (9).
    """
    t0 = time.perf_counter()
    validate_plant(P, nmeas, ncon)
    opts = SynthesisOptions.build(options, method=method, solver=solver, gamma_tol=gamma_tol,
                                  regularisation=regularisation, domain=domain,
                                  structure=structure)
    if opts.method == "lmi":
        opts = replace(opts, solver=check_solver(opts.solver))
    # the existence conditions first (PBH): a stabilising controller exists if and only if
    # (A, B2) is stabilisable and (C2, A) detectable; past them every failure is numerical
    hint = infeasibility_hint(P, nmeas, ncon)
    if hint:
        raise InfeasibleError(f"no internally stabilising controller exists: {hint}")
    best, lower, attempts = run_table(P, nmeas, ncon, opts)
    if best is None:
        certified = any(a.gamma_claimed is not None for a in attempts)
        kind = CertificateError if certified else SolverError
        exc = kind(
            f"{opts.method}: no strategy returned a certified controller although one exists "
            f"(the PBH tests pass); attempts:\n{format_attempts(attempts)}\n"
            "try the other method, domain='discrete'/'continuous' or a larger gamma_tol")
        exc.attempts = attempts
        raise exc
    K, cl, cert, cand, name = best
    converged = lower is not None and cert.norm <= lower * (1.0 + opts.gamma_tol)
    return HinfResult(K=K, gamma=cert.norm, gamma_lower=lower, closed_loop=cl,
                      method=opts.method, solver=opts.solver if opts.method == "lmi" else None,
                      status="converged" if converged else "feasible",
                      iterations=int(sum(a.levels for a in attempts)),
                      wall_time=time.perf_counter() - t0, certificate=cert,
                      attempts=attempts, strategy=name)
