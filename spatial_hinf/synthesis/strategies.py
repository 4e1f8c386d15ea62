"""The strategy table of :func:`~spatial_hinf.synthesis.hinfsyn` and the loop that runs it.

A strategy is a chain of reductions (:mod:`.reductions`) ending in a solver. The loop
tries, in table order, every strategy of the requested method that applies to the plant;
it certifies each answer on the original plant, keeps the best certified controller and
stops as soon as that one is within ``gamma_tol`` of a lower bound some exactly reduced
attempt justified, when an answer is settled (:func:`_settled`), or when the budget
(attempts, seconds) is spent.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import InfeasibleError, SolverError
from ..lti import Partition, bilinear_scale, make_ss, partition
from .certificate import certify, disturbance_feedforward, plant_size
from .lmi import lmi_continuous, lmi_df_discrete, sdp_deadline
from .options import SynthesisOptions
from .reductions import (
    Balance,
    Bilinear,
    Chain,
    Congruence,
    FrequencyScale,
    NormaliseD,
    Regularise,
    RemoveD22,
    ScaleZ,
    Tustin,
    Whiten,
    gramian_coordinates,
    tustin_scale,
)
from .result import Attempt
from .riccati import (
    continuous_level,
    discrete_controller,
    fi_gains,
    fi_solution,
    rank_deficient,
)
from .search import ACHIEVED_RTOL, LevelOutcome, verified_search

__all__ = ["STRATEGIES", "Strategy", "Candidate", "run_table", "strategy_table"]

log = logging.getLogger("spatial_hinf.synthesis")

Controller = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Candidate:
    """A solver's answer, in the coordinates of the plant it was solved for
    (:meth:`back` maps it through the chain that led there)."""

    k: Controller
    claimed: float
    lower: float | None
    optimum: float | None  # the solver's own optimum: an estimate (a proof only via ``lower``)
    status: str
    levels: int
    reductions: tuple[str, ...]
    #: the solver's other verified controllers, ``(k, claimed)`` by increasing claim
    others: tuple = ()

    def back(self, chain: Chain) -> Candidate:
        """The answer before ``chain``: controllers inverted, levels times its factor, its
        reductions first. Another controller the chain cannot map back (a pole at
        ``z = -1`` of a Tustin image) is dropped."""
        f = chain.level_factor
        others = []
        for k, claimed in self.others:
            try:
                others.append((chain.invert(k), claimed * f))
            except (SolverError, np.linalg.LinAlgError, ValueError):
                continue
        return Candidate(chain.invert(self.k), self.claimed * f,
                         None if self.lower is None else self.lower * f,
                         None if self.optimum is None else self.optimum * f, self.status,
                         self.levels, chain.names + self.reductions, tuple(others))


# ----------------------------------------------------------------- riccati searches
def _certified_norm(pt: Partition, k: Controller, opts: SynthesisOptions) -> float:
    """Certified norm of ``F_l(pt, K)`` (closed loop stable and evaluable), else ``inf``.

    Any stabilising controller's norm bounds the optimum, whatever level it was built at:
    the central controllers of levels just below the optimum, where the algebraic test
    can still pass, are often the closest to it. A plant-copy controller is compared by
    the norm of the exact copy (:func:`certify`'s ``ideal``); the answer's own rounded
    matrices are certified when it leaves the table (:func:`run_table`).
    """
    if not all(np.all(np.isfinite(m)) for m in k):
        return np.inf
    n_y, n_u = pt.C2.shape[0], pt.B2.shape[1]
    _, _, cert = certify(pt.to_ss(), make_ss(*k, pt.dt), n_y, n_u, np.inf,
                         opts.certificate_tol, opts.max_pole_ratio, ideal=True)
    return cert.norm if cert.ok else np.inf


def level_test(pt: Partition, opts: SynthesisOptions, eps: float = 0.0):
    """The Riccati level test of ``pt``'s domain on its exact (``eps > 0``: regularised) chain.

    ``pt`` has ``D22 = 0``. Returns ``(chain, level, d_bound)``: ``level(g) -> (controller
    or None, reason, decisive)`` in the chain's coordinates, ``decisive`` marking a rejection
    by an algebraic condition (the level is below the optimum); ``d_bound`` is the ``D11``
    bound of the continuous test (no level at or below it is admissible), else 0.
    """
    chain = Chain()
    sing12, sing21 = rank_deficient(pt)
    work = pt
    if eps > 0.0:
        work = chain.apply(work, Regularise(eps, sing12, sing21))
    if pt.discrete:
        work = chain.apply(work, Whiten(), Balance())

        def discrete_level(g: float):
            # the level g is tested as z / g at level one: the same central controller,
            # but the symplectic pencils' blocks stay of the size of ||P|| / g instead of
            # mixing g^2 with the plant's scale (which rounds them to unit-circle pencils)
            k = discrete_controller(work.replace(C1=work.C1 / g, D11=work.D11 / g,
                                                 D12=work.D12 / g), 1.0)
            return (k, "discrete FI/FC Riccati test failed", True) if k is None else (k, "", False)

        return chain, discrete_level, 0.0
    nd = NormaliseD()
    work = chain.apply(work, nd, Balance(), FrequencyScale())

    def level(g: float):
        return continuous_level(work, g, nd.d_bound, opts.psd_rtol)

    return chain, level, nd.d_bound


def largest_rejected(pt: Partition, levels: list[float], opts: SynthesisOptions) -> float | None:
    """The largest of ``levels`` that the exact Riccati test of a regular ``pt`` rejects (a
    proof that it is below the optimum), or ``None``; always ``None`` for a singular plant,
    whose regularised tests prove nothing."""
    if any(rank_deficient(pt)):
        return None
    try:
        level = level_test(pt, opts)[1]
    except (np.linalg.LinAlgError, ValueError):
        return None
    for g in sorted(levels, reverse=True):
        try:
            k, _, decisive = level(g)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if k is None and decisive:
            return g
    return None


def riccati_search(pt: Partition, opts: SynthesisOptions, tol: float, eps: float = 0.0):
    """Verified gamma search with the Riccati level test of ``pt``'s domain
    (:func:`level_test`); every level's controller is mapped back and certified on
    ``pt`` itself. ``eps > 0`` regularises a rank-deficient ``D12``/``D21`` first (then
    no rejection is a lower bound: the regularised problem is a different one).
    Returns ``(SearchResult or None, reductions)``.
    """
    chain, level, d_bound = level_test(pt, opts, eps)

    def evaluate(g: float) -> LevelOutcome:
        try:
            k, why, decisive = level(g)
        except (np.linalg.LinAlgError, ValueError) as exc:
            return LevelOutcome(None, np.inf, False, f"linear algebra failed ({exc})")
        if k is None:
            return LevelOutcome(None, np.inf, decisive and eps == 0.0, why)
        try:
            kb = chain.invert(k)
        except (np.linalg.LinAlgError, SolverError) as exc:
            return LevelOutcome(None, np.inf, False, str(exc))
        nrm = _certified_norm(pt, kb, opts)
        why = "" if nrm <= g else ("not certified" if nrm == np.inf else "norm above level")
        return LevelOutcome(kb, nrm, False, why)

    floor = d_bound if eps == 0.0 else 0.0
    # a regularised level's central controller is central for the regularised plant, not
    # for pt: its norm on pt is not tied to the level
    res = verified_search(evaluate, plant_size(pt), tol=tol, max_levels=opts.max_levels,
                          floor=floor, achieved_rtol=ACHIEVED_RTOL if eps == 0.0 else 0.0)
    return res, chain.names


def _riccati_regular(pt: Partition, opts: SynthesisOptions, tol: float, memo: dict):
    res, names = riccati_search(pt, opts, tol)
    if res is None:
        raise SolverError("no level certified" + _last(res))
    done = res.lower is not None and res.norm <= res.lower * (1.0 + tol)
    return Candidate(res.controller, res.norm, res.lower, res.lower,
                     "converged" if done else "bracket-open", res.levels, names)


def _riccati_image(pt: Partition, opts: SynthesisOptions, tol: float, memo: dict):
    """The discrete search on the Tustin image of a singular continuous plant. The image is
    regular (``D12 = P12(tw)``) but keeps ``P12``'s zero at ``s = infinity``, now at
    ``z = -1`` on the unit circle, outside the assumptions of the discrete theorem: its
    certified controllers are valid, its rejections bound nothing."""
    return replace(_riccati_regular(pt, opts, tol, memo), lower=None, optimum=None,
                   status="feasible")


def _riccati_regularised(pt: Partition, opts: SynthesisOptions, tol: float, memo: dict):
    """Regularised searches over the bounded geometric range of ``eps`` (factor
    ``10^-1/2``, :attr:`SynthesisOptions.regularisation_steps` values), the best certified
    controller kept. The regularised optimum falls like O(eps) towards the infimum while
    the central controller's gain grows like 1/eps, so the certified norm is not monotone
    in ``eps``: no early stop, every controller is an upper bound on the true problem."""
    best, levels, names = None, 0, ()
    for j in range(opts.regularisation_steps):
        eps = opts.regularisation * 10.0 ** (-0.5 * j)
        res, names = riccati_search(pt, opts, tol, eps)
        levels += res.levels if res is not None else 0
        if res is not None and (best is None or res.norm < best.norm):
            best = res
    if best is None:
        raise SolverError("no regularised level certified")
    return Candidate(best.controller, best.norm, None, None, "feasible", levels, names)


def _last(res: Any) -> str:
    return "" if res is None or not res.reasons else f" (last: {res.reasons[-1]})"


# ----------------------------------------------------------------- LMI solves
#: Relative accuracy of the Riccati pre-design that sets an LMI's z scale and coordinates:
#: the LMI then sees an optimum within 1e-3 of one, and coordinates of a level that close.
PREDESIGN_TOL = 1e-3


def _predesign(pt: Partition, opts: SynthesisOptions):
    """A coarse certified Riccati design on ``pt`` (:data:`PREDESIGN_TOL`): the z scale and
    the coordinates of the LMI. ``None`` if none certifies."""
    coarse = replace(opts, max_levels=min(opts.max_levels, 24))
    try:
        if not any(rank_deficient(pt)):
            res, _ = riccati_search(pt, coarse, PREDESIGN_TOL)
        else:
            res, _ = riccati_search(pt, coarse, PREDESIGN_TOL, eps=1e-4)
    except (np.linalg.LinAlgError, ValueError, SolverError):
        return None
    return res


def _memo_predesign(pt: Partition, opts: SynthesisOptions, memo: dict):
    """:func:`_predesign` of ``pt``, once per call (rows of one domain share it)."""
    if ("predesign", id(pt)) not in memo:
        memo[("predesign", id(pt))] = _predesign(pt, opts)
    return memo[("predesign", id(pt))]


def _lmi_in(coordinates: str, one_matrix: bool, bound: bool = True) -> Callable[..., Candidate]:
    """An LMI solve posed in ``coordinates``: ``"gramian"`` (the closed-loop Gramians of a
    coarse certified Riccati design equal and diagonal, so that the LMI's ``R`` and ``S``
    are balanced), ``"riccati"`` (the full-information Riccati solution the identity, for
    the one-matrix LMI) or ``"balanced"`` (the plant's own balanced states); ``z`` scaled
    by the design's norm (an optimum of about one) and, in continuous time, frequencies by
    the largest pole. ``one_matrix``: the disturbance-feedforward LMI (the output-feedback
    optimum is the full-information one), else the elimination LMIs of Gahinet & Apkarian
    (1994). ``bound=False``: the row's SDP optimum justifies no lower bound (see
    :func:`_lmi_answer`)."""

    def solve(pt: Partition, opts: SynthesisOptions, tol: float, memo: dict) -> Candidate:
        with sdp_deadline(memo["deadline"]):
            return _lmi_row(pt, opts, tol, memo)

    def _lmi_row(pt: Partition, opts: SynthesisOptions, tol: float, memo: dict) -> Candidate:
        chain = Chain()
        pre = _memo_predesign(pt, opts, memo)
        g0 = 1.0
        if pre is not None:
            g0 = pre.norm
        elif memo.get("native") is not None and memo["native"] is not pt:
            # the domain maps are exact: a design certified on the plant's own domain
            # gives this domain's z scale as well (its Gramians are another domain's)
            native = _memo_predesign(memo["native"], opts, memo)
            g0 = 1.0 if native is None else native.norm
        # an optimum at rounding level (exact cancellation) gives no z scale: the plant's
        # own size, to rounding, takes its place
        g0 = max(g0, ZERO_LEVEL * plant_size(pt))
        work = pt
        if coordinates == "gramian" and pre is not None:
            t = gramian_coordinates(pt, pre.controller)
            work = work if t is None else chain.apply(work, t)
        work = chain.apply(work, ScaleZ(g0))
        if coordinates == "riccati":
            t = _x_coordinates(work, 1.0 + X_LEVEL)
            work = work if t is None else chain.apply(work, t)
        if one_matrix and pt.discrete:
            out = lmi_df_discrete(work, disturbance_feedforward(pt), solver=opts.solver,
                                  gamma_tol=tol)
            return _lmi_answer(pt, chain, out, opts, bound)
        if not pt.discrete:
            work = chain.apply(work, FrequencyScale())
        out = lmi_continuous(work, solver=opts.solver, gamma_tol=tol, discrete=pt.discrete,
                             structure="auto" if one_matrix else "general")
        # (a singular plant's SDP optimum is no bound: largest_rejected claims none)
        return _lmi_answer(pt, chain, out, opts, bound)

    return solve


def _lmi_answer(pt: Partition, chain: Chain, out: Any, opts: SynthesisOptions,
                bound: bool) -> Candidate:
    """An LMI outcome in the units of the strategy's plant ``pt``, with the lower bound it
    justifies.

    The SDP's optimum is a numerical estimate, not a proof: where the optimal ``(R, S)``
    are nearly unbounded (a nearly singular Riccati solution) an interior-point solver
    stops with its residuals small relative to its large iterates, and its objective can
    then lie above the infimum by far more than its tolerance. So the optimum only
    proposes levels, ``(1 - rtol 10^j)`` times it (``rtol =``
    :attr:`SynthesisOptions.lmi_bound_rtol`, ``j = 0, 1, 2``), with the controller's norm
    divided by ``1 + gamma_tol`` (rejected, it makes the answer converged), and the largest
    one the exact Riccati test of ``pt`` rejects (:func:`largest_rejected`) is the bound.
    ``bound=False``: none is claimed (the Tustin image of a singular continuous plant keeps
    its zero at ``z = -1``, on the unit circle, where the discrete test's rejections bound
    nothing). The optimum itself is returned in every case, as the estimate
    :func:`_settled` compares with."""
    cand = Candidate((out.ak, out.bk, out.ck, out.dk), out.gamma, None, out.gamma_opt,
                     out.status, out.iterations, (), out.others)
    cand = cand.back(chain)
    if not bound:
        return cand
    levels = [cand.optimum * (1.0 - opts.lmi_bound_rtol * 10.0 ** j) for j in range(3)]
    # and the level whose rejection proves the controller's norm within gamma_tol of the
    # optimum (the optimum can lie below the norm by the reconstruction's loss), for the
    # norm as the certificate recomputes it (to ACHIEVED_RTOL)
    levels.append(out.norm * chain.level_factor * (1.0 + ACHIEVED_RTOL) / (1.0 + opts.gamma_tol))
    return replace(cand, lower=largest_rejected(pt, levels, opts))


#: Level, relative to the plant's size (:func:`~.certificate.plant_size`), below which a
#: certified norm is zero to rounding.
ZERO_LEVEL = 1e-8


#: Relative height above the pre-design's certified level at which the full-information
#: Riccati solution defines the DF LMI's coordinates: ``X`` grows without bound as the
#: level approaches the optimum, so the coordinates come from a level safely above it.
X_LEVEL = 1e-2


def _x_coordinates(work: Partition, g: float) -> Congruence | None:
    """``x = T x~`` with ``T' X T = I`` for the full-information Riccati solution ``X`` at
    level ``g`` (``None`` if it does not exist), so that the one-Lyapunov-matrix LMI's
    ``R = g X^{-1}`` is near ``g I``. ``X`` is singular along directions the cost does not
    see: a relative floor of 1e-11 keeps ``T`` finite there."""
    if work.discrete:
        sol = fi_gains(work.A, work.B1, work.B2, work.C1, work.D11, work.D12, g)
        x = None if sol is None else sol[0]
    else:
        x = fi_solution(work, g)
    if x is None:
        return None
    lam, v = np.linalg.eigh(0.5 * (x + x.T))
    lam = np.maximum(lam, 0.0) + 1e-11 * max(float(lam[-1]), 1e-300)
    return Congruence(v / np.sqrt(lam), (v * np.sqrt(lam)).T, name="riccati-coordinates")


# ----------------------------------------------------------------- the table
@dataclass(frozen=True)
class Strategy:
    """One row of the table: a domain chain, a solver and when it applies.

    ``domain`` maps the plant (``D22`` removed) to the solver's domain: ``"native"``,
    ``"bilinear"`` (discrete -> continuous; ``"bilinear-singular"``: only for a plant that
    is singular in discrete time) or ``"tustin"`` (continuous -> discrete, singular
    continuous plants only).
    ``applies(pt, opts)`` is evaluated on the plant in that domain.
    """

    name: str
    method: str
    domain: str
    applies: Callable[[Partition, SynthesisOptions], bool]
    solve: Callable[[Partition, SynthesisOptions, float, dict], Candidate]
    when: str


def _regular(pt: Partition, opts: SynthesisOptions) -> bool:
    return not any(rank_deficient(pt))


def _singular(pt: Partition, opts: SynthesisOptions) -> bool:
    return any(rank_deficient(pt))


def _df(pt: Partition, opts: SynthesisOptions) -> bool:
    return opts.structure == "auto" and disturbance_feedforward(pt) is not None


def _lmi_domain(which: str) -> Callable[[Partition, SynthesisOptions], bool]:
    return lambda pt, opts: opts.domain in ("auto", which)


#: The strategies, in the order they are tried (``hinfsyn`` runs the rows of its method).
#: Per domain, the rows cheapest per certified answer come first (the continuous-time LMIs
#: of a discrete plant's bilinear image have blocks half the size of the discrete ones).
#: Within a domain the closed-loop Gramian coordinates of the pre-design come first: they
#: make ``R`` and ``S`` near the optimum equal and diagonal whatever the plant's own
#: realisation, where the plant's diagonal balancing equalises only the row and column
#: norms of its matrices.
#: A second set of coordinates in the same domain is tried only for regular plants: there
#: the optimum is attained, so another conditioning of the same SDP can still move the
#: answer; for a singular plant (R, S) grow without bound towards the infimum in any
#: coordinates, and the other domain's row is the one that sees a different problem. (The
#: bilinear image of a discrete plant that is singular in discrete time is regular unless
#: ``P12``, ``P21`` vanish at ``z = -1``; both of its rows run.)
STRATEGIES: tuple[Strategy, ...] = (
    Strategy("riccati-discrete", "riccati", "native", lambda pt, o: pt.discrete and _regular(pt, o),
             _riccati_regular, "discrete plant, D12/D21 of full rank"),
    Strategy("riccati-bilinear", "riccati", "bilinear", _regular, _riccati_regular,
             "discrete plant whose bilinear image is regular"),
    Strategy("riccati-continuous", "riccati", "native",
             lambda pt, o: not pt.discrete and _regular(pt, o), _riccati_regular,
             "continuous plant, D12/D21 of full rank"),
    Strategy("riccati-tustin", "riccati", "tustin",
             lambda pt, o: o.domain != "continuous" and _regular(pt, o), _riccati_image,
             "singular continuous plant whose Tustin image is regular"),
    Strategy("riccati-regularised", "riccati", "bilinear-singular", _singular,
             _riccati_regularised,
             "discrete plant singular in both domains (approximation)"),
    Strategy("riccati-regularised", "riccati", "native",
             lambda pt, o: not pt.discrete and _singular(pt, o), _riccati_regularised,
             "singular continuous plant (approximation)"),
    Strategy("lmi-df", "lmi", "native", _df, _lmi_in("riccati", True),
             "disturbance-feedforward plant"),
    Strategy("lmi-df-gramian", "lmi", "native", _df, _lmi_in("gramian", True),
             "disturbance-feedforward plant, the other coordinates"),
    Strategy("lmi-df-bilinear", "lmi", "bilinear", _df, _lmi_in("gramian", True),
             "discrete disturbance-feedforward plant, the one-matrix LMI in continuous time"),
    Strategy("lmi-bilinear", "lmi", "bilinear", _lmi_domain("continuous"),
             _lmi_in("gramian", False), "discrete plant, LMIs in continuous time"),
    Strategy("lmi-bilinear-balanced", "lmi", "bilinear", _lmi_domain("continuous"),
             _lmi_in("balanced", False), "discrete plant, continuous time, the other coordinates"),
    Strategy("lmi-discrete", "lmi", "native",
             lambda pt, o: pt.discrete and _lmi_domain("discrete")(pt, o),
             _lmi_in("gramian", False), "discrete plant, LMIs in discrete time"),
    Strategy("lmi-discrete-balanced", "lmi", "native",
             lambda pt, o: pt.discrete and _regular(pt, o) and _lmi_domain("discrete")(pt, o),
             _lmi_in("balanced", False),
             "regular discrete plant, discrete time, the other coordinates"),
    Strategy("lmi-tustin", "lmi", "tustin",
             lambda pt, o: o.domain != "continuous",
             # (balanced states: near-optimal controllers of the image have a pole near
             # z = -1, the zero at s = infinity, which dominates their closed-loop Gramians)
             _lmi_in("balanced", False, bound=False),
             "singular continuous plant, LMIs on its Tustin image"),
    Strategy("lmi-continuous", "lmi", "native", lambda pt, o: not pt.discrete,
             _lmi_in("gramian", False), "continuous plant"),
    Strategy("lmi-continuous-balanced", "lmi", "native",
             lambda pt, o: not pt.discrete and _regular(pt, o),
             _lmi_in("balanced", False), "regular continuous plant, the other coordinates"),
)


def _domain_chain(pt: Partition, domain: str) -> tuple[Chain, Partition] | None:
    """The exact chain to the strategy's domain (``D22`` removed, states balanced)."""
    chain = Chain()
    if domain in ("bilinear", "bilinear-singular"):
        if not pt.discrete or (domain == "bilinear-singular" and not any(rank_deficient(pt))):
            return None
        work = chain.apply(pt, Bilinear(bilinear_scale(pt.dt)), RemoveD22(), Balance())
    elif domain == "tustin":
        if pt.discrete or not any(rank_deficient(pt)):
            return None
        work = chain.apply(pt, RemoveD22(), Balance())
        work = chain.apply(work, Tustin(tustin_scale(work.A)), RemoveD22(), Balance())
    else:
        work = chain.apply(pt, RemoveD22(), Balance())
    return chain, work


def strategy_table(method: str | None = None) -> str:
    """The table as text (rendered in the docs page "How hinfsyn works")."""
    rows = [f"{'#':>2}  {'strategy':<22} {'method':<8} {'domain':<17} applies to"]
    for i, s in enumerate(STRATEGIES, 1):
        if method is None or s.method == method:
            rows.append(f"{i:>2}  {s.name:<22} {s.method:<8} {s.domain:<17} {s.when}")
    return "\n".join(rows)


def _settled(cand: Candidate, norm: float, tol: float) -> bool:
    """Whether a certified answer ends the search without proving optimality: the certified
    norm and its solver's optimum agree to ``gamma_tol`` both ways. Later rows pose the
    same problem in other coordinates or domains, so they can improve on it only by the
    inaccuracy of that optimum, while each costs as much again. The optimum is an estimate,
    not a bound (where the optimal ``(R, S)`` are unbounded, as for a singular plant whose
    infimum is not attained, it can lie above the infimum), so the status stays
    "feasible" unless a bound is justified. An optimum the solver reports as inaccurate
    is no such estimate: it settles nothing."""
    opt = cand.optimum
    return bool(opt is not None and cand.status != "optimal_inaccurate"
                and norm <= opt * (1.0 + tol) and opt <= norm * (1.0 + tol))


def _certify_first(P: Any, nmeas: int, ncon: int, cand: Candidate, opts: SynthesisOptions):
    """The candidate's answer certified on ``P``; if it fails, its other verified
    controllers by increasing claim until one passes. The chains are exact in exact
    arithmetic, but mapping a high-gain controller back (the Tustin image's, whose pole
    near ``z = -1`` becomes one near ``s = infinity``) can round its response by more than
    the certificate's slack; a controller of a slightly higher level has less gain.
    Returns ``(K, closed loop, certificate, claim, message)`` of the accepted one, else of
    the answer."""
    first = None
    for i, (k, claimed) in enumerate(((cand.k, cand.claimed), *cand.others)):
        K, cl, cert = certify(P, make_ss(*k, P.dt), nmeas, ncon, claimed,
                              opts.certificate_tol, opts.max_pole_ratio)
        if first is None:
            first = (K, cl, cert, claimed, cert.describe())
        if cert.ok:
            why = "" if i == 0 else f"{i} lower controller(s) rejected, first: {first[4]}"
            return K, cl, cert, claimed, why
    return first


def run_table(P: Any, nmeas: int, ncon: int, opts: SynthesisOptions):
    """Run the applicable strategies; ``(best, lower, attempts)`` with ``best`` as
    ``(K, closed_loop, certificate, Candidate, strategy name)`` or ``None``."""
    pt = partition(P, nmeas, ncon)
    t0 = time.perf_counter()
    attempts: list[Attempt] = []
    best: tuple | None = None
    lower: float | None = None
    tol = opts.gamma_tol
    domains: dict[str, Any] = {}
    # per-call data shared by rows: the LMI pre-design, the SDPs' deadline
    memo: dict[Any, Any] = {"deadline": t0 + opts.time_budget}
    settled = False
    domains["native"] = _domain_chain(pt, "native")
    memo["native"] = domains["native"][1]
    for s in STRATEGIES:
        if s.method != opts.method or len(attempts) >= opts.max_attempts:
            continue
        if time.perf_counter() - t0 > opts.time_budget:
            break
        if best is not None and lower is not None and best[2].norm <= lower * (1.0 + tol):
            break
        if settled:
            break
        t1 = time.perf_counter()
        try:
            if s.domain not in domains:  # each domain's exact chain once per call
                domains[s.domain] = _domain_chain(pt, s.domain)
            dom = domains[s.domain]
            if dom is None or not s.applies(dom[1], opts):
                continue
            chain, work = dom
            cand = s.solve(work, opts, tol, memo).back(chain)
        except (SolverError, InfeasibleError, np.linalg.LinAlgError, ValueError) as exc:
            attempts.append(Attempt(s.name, (s.domain,), None, None, None, type(exc).__name__,
                                    str(exc), 0, time.perf_counter() - t1))
            log.debug("%s: %s: %s", s.name, type(exc).__name__, exc)
            continue
        K, cl, cert, claimed, why = _certify_first(P, nmeas, ncon, cand, opts)
        ok = cert.ok
        low = cand.lower if cand.lower is not None and cand.lower <= cert.norm else None
        attempts.append(Attempt(s.name, cand.reductions, claimed,
                                cert.norm if ok else None, low, cand.status, why, cand.levels,
                                time.perf_counter() - t1))
        log.debug("%s: claimed %.8g, %s", s.name, cand.claimed, cert.describe())
        settled = ok and _settled(cand, cert.norm, tol)
        if ok and (best is None or cert.norm < best[2].norm):
            best = (K, cl, cert, cand, s.name)
        if ok and low is not None and (lower is None or low > lower):
            lower = low
    if best is not None and lower is not None and lower > best[2].norm:
        lower = None
    return best, lower, tuple(attempts)
