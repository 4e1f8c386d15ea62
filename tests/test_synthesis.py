"""Acceptance tests of :func:`spatial_hinf.synthesis.hinfsyn` (issue 5).

Reference values carry their source: gamma_opt = 111.29319 of the SLICOT SB10DD example is
from DESIGN section 10 (bisection with stability checks and, independently, bilinear map +
SB10AD).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import control
import numpy as np
import pytest

from spatial_hinf.errors import InfeasibleError, InputError, SolverError
from spatial_hinf.synthesis import (
    STATUS_MAP,
    AssumptionReport,
    Certificate,
    HinfResult,
    check_assumptions,
    hinf_norm,
    hinfsyn,
    lft,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fixtures_synthesis import (  # noqa: E402
    SB10DD_GAMMA_OPT,
    flexible_preview_plant,
    peak_mp,
    random_plant,
    sb10dd_example,
)

GAMMA_SB10DD = SB10DD_GAMMA_OPT  # DESIGN.md section 10; tests/data/README.md

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _check_result(r: HinfResult, P: control.StateSpace, nmeas: int, ncon: int) -> None:
    """Everything a returned controller must satisfy, recomputed here."""
    assert isinstance(r, HinfResult)
    assert r.K.dt == P.dt or (not P.dt and not r.K.dt)
    assert np.isfinite(r.gamma)
    assert r.certificate.ok and r.certificate.stable
    cl = lft(P, r.K, nmeas, ncon)
    h = hinf_norm(cl)
    if h != pytest.approx(r.gamma, rel=r.certificate.tol):
        # the full loop of a high-gain plant-copy controller cancels the copy's error
        # states only in its response, to rounding of eps times the gain, in double
        # precision: its norm is checked in 60-digit arithmetic instead
        h = peak_mp(cl)
        assert h <= r.gamma * (1 + 1e-6)
    assert h <= r.certificate.gamma_claimed * (1 + r.certificate.tol)
    if r.gamma_lower is not None and r.method == "riccati":
        assert r.gamma_lower <= r.gamma * (1 + 1e-9)


# ------------------------------------------------------------------------ SB10DD example
@pytest.fixture(scope="module")
def sb10dd():
    """The example plant, vendored in tests/data (never skipped: a fresh clone has it)."""
    return sb10dd_example()


def test_sb10dd_riccati(sb10dd) -> None:
    P, nm, nc = sb10dd
    r = hinfsyn(P, nm, nc, method="riccati", gamma_tol=1e-6)
    _check_result(r, P, nm, nc)
    assert r.gamma == pytest.approx(GAMMA_SB10DD, rel=1e-5)
    assert r.gamma_lower <= GAMMA_SB10DD * (1 + 1e-7)


@pytest.mark.parametrize("domain", ["auto", "continuous", "discrete"])
def test_sb10dd_lmi(sb10dd, domain) -> None:
    """Measured: 1.4e-6 (continuous), 1.8e-6 (discrete) above gamma_opt at gamma_tol 1e-6;
    with Clarabel's default static regularisation (1e-8) the elimination optimum alone
    stalled 2e-5..3e-5 high."""
    P, nm, nc = sb10dd
    r = hinfsyn(P, nm, nc, method="lmi", gamma_tol=1e-6, domain=domain)
    _check_result(r, P, nm, nc)
    # the SDP optimum's levels carry the solver's accuracy (lmi_bound_rtol = 1e-5) and
    # cannot prove 1e-6; the level norm / (1 + gamma_tol) can (measured: discrete, bound
    # 111.2931426, 9.9e-7 below the answer): "converged" only with a bound that the
    # answer is within gamma_tol of and that is consistent with SLICOT's optimum
    if r.status == "converged":
        assert r.gamma <= r.gamma_lower * (1 + 1e-6)
        assert r.gamma_lower <= GAMMA_SB10DD * (1 + 1e-7)
    else:
        assert r.status == "feasible"
    assert r.gamma == pytest.approx(GAMMA_SB10DD, rel=1e-5)


def test_sb10dd_lmi_certified(sb10dd) -> None:
    P, nm, nc = sb10dd
    r = hinfsyn(P, nm, nc, method="lmi", gamma_tol=1e-5)
    _check_result(r, P, nm, nc)
    assert r.gamma >= GAMMA_SB10DD * (1 - 1e-7)  # a certified norm is never below the optimum


# ------------------------------------------------------------------------ random plants


def _both_agree(P, nm, nc) -> tuple[HinfResult, HinfResult]:
    """Riccati and LMI designs at gamma_tol 1e-5, each fully checked, agreeing to 1e-4."""
    rr = hinfsyn(P, nm, nc, method="riccati", gamma_tol=1e-5)
    rl = hinfsyn(P, nm, nc, method="lmi", gamma_tol=1e-5)
    for r in (rr, rl):
        _check_result(r, P, nm, nc)
    assert rl.gamma == pytest.approx(rr.gamma, rel=1e-4)
    return rr, rl


#: Plants of seeds 0-39 on which the two methods are documented not to agree within 1e-4,
#: with the reason (the population counts live in benchmarks/population.py).
KNOWN_DISAGREEMENTS: dict[int, str] = {}


@pytest.mark.parametrize("seed", range(40))
def test_random_plant_both_methods(seed: int) -> None:
    """Seeded random plants (continuous/discrete, regular/singular, with and without D22):
    both methods return certified controllers that agree within 1e-4."""
    if seed in KNOWN_DISAGREEMENTS:
        pytest.xfail(KNOWN_DISAGREEMENTS[seed])
    P, nm, nc = random_plant(seed)
    _both_agree(P, nm, nc)


def test_tighter_tolerance_is_never_worse() -> None:
    """Criterion 4 of issue 14: on a regular and a singular plant, gamma_tol 1e-6 gives a
    certified norm no larger than gamma_tol 1e-3 (the level sequence extends)."""
    for seed in (1, 12):
        P, nm, nc = random_plant(seed)
        loose = hinfsyn(P, nm, nc, method="riccati", gamma_tol=1e-3)
        tight = hinfsyn(P, nm, nc, method="riccati", gamma_tol=1e-6)
        assert tight.gamma <= loose.gamma * (1 + 1e-12)


def test_zero_optimum_is_certified_at_rounding_level() -> None:
    """A continuous disturbance-feedforward plant whose optimum is zero (exact cancellation,
    seed 214): the Riccati answer's own loop and the search's exact copy evaluate to two
    different rounding noises (3.0e-14 against a claim of 7.1e-15), which the certificate
    accepts below its rounding floor instead of raising CertificateError."""
    from spatial_hinf.lti import partition
    from spatial_hinf.synthesis.certificate import ROUNDING_LEVEL, plant_size

    P, nm, nc = random_plant(214)
    r = hinfsyn(P, nm, nc, method="riccati", gamma_tol=1e-5)
    assert r.certificate.ok and r.certificate.stable
    assert r.gamma <= ROUNDING_LEVEL * plant_size(partition(P, nm, nc))


def test_certificate_floor_waives_only_a_rounding_level_claim() -> None:
    """``Certificate.ok``: below the floor the claim is not compared; above it, it is."""
    cert = Certificate(-1.0, True, 3e-14, 7e-15, 1e-4, floor=1e-12)
    assert cert.ok
    assert not dataclasses.replace(cert, norm=2e-12).ok
    assert dataclasses.replace(cert, norm=2e-12, gamma_claimed=2e-12).ok


def test_an_inaccurate_sdp_optimum_settles_nothing() -> None:
    """The table stops early on an answer whose certified norm and SDP optimum agree, but
    not when the SDP was solved only to ``optimal_inaccurate`` accuracy (a row that stopped
    there 1.2 % above the optimum ended the search)."""
    from spatial_hinf.synthesis.strategies import Candidate, _settled

    k = tuple(np.zeros((1, 1)) for _ in range(4))
    cand = Candidate(k, 1.0, None, 1.0, "optimal", 1, ())
    assert _settled(cand, 1.0, 1e-4)
    assert not _settled(dataclasses.replace(cand, status="optimal_inaccurate"), 1.0, 1e-4)


def test_lmi_lower_bound_is_proved() -> None:
    """A regular discrete plant with ``D22`` whose SDP optimum lies above the optimum the
    Riccati method certifies (an interior-point objective is no proof): the LMI's
    ``gamma_lower`` is a level the exact Riccati test rejects, so it lies below every
    certified norm, the Riccati method's included."""
    P, nm, nc = random_plant(135)
    rl = hinfsyn(P, nm, nc, method="lmi", gamma_tol=1e-5)
    rr = hinfsyn(P, nm, nc, method="riccati", gamma_tol=1e-5)
    assert rl.gamma_lower is not None
    assert rl.gamma_lower <= min(rl.gamma, rr.gamma)


def test_status_is_honest() -> None:
    """"converged" only with a lower bound within gamma_tol; otherwise "feasible"."""
    for seed in (0, 1, 12, 13):
        P, nm, nc = random_plant(seed)
        for method in ("riccati", "lmi"):
            r = hinfsyn(P, nm, nc, method=method, gamma_tol=1e-4)
            if r.status == "converged":
                assert r.gamma_lower is not None
                assert r.gamma <= r.gamma_lower * (1 + 1e-4)
            else:
                assert r.status == "feasible"
            assert r.gamma_lower is None or r.gamma_lower <= r.gamma
            assert r.attempts and r.strategy in {a.strategy for a in r.attempts}


@pytest.mark.slow
@pytest.mark.parametrize("seed", [24, 48, 84])
def test_singular_continuous_via_tustin(seed) -> None:
    """D12 = 0 continuous plants (infimum not attained: unbounded gain): the LMI, which tries
    the Tustin image first, agrees with Riccati within 1e-4 and is no worse than the LMI
    posed in continuous time only."""
    P, nm, nc = random_plant(seed)
    assert not np.any(np.asarray(P.D)[: P.noutputs - nm, P.ninputs - nc:])  # D12 = 0
    _, rl = _both_agree(P, nm, nc)
    rc = hinfsyn(P, nm, nc, method="lmi", gamma_tol=1e-5, domain="continuous")
    _check_result(rc, P, nm, nc)
    assert rl.gamma <= rc.gamma * (1 + 1e-9)


def test_lmi_rebalancing_follows_gamma() -> None:
    """Seed 392 (continuous, regular; square D12 and D21, singular Riccati X and Y): the
    optimal (R, S) lie at infinity, so the self-balanced re-solves lower gamma while the
    spread grows. Stopping at the first growth left the LMI 2.2e-4 above Riccati;
    following gamma, measured 2.8e-6."""
    P, nm, nc = random_plant(392)
    _both_agree(P, nm, nc)


def test_df_certificate_is_the_returned_controllers() -> None:
    """Seed 377 (discrete, disturbance feedforward, A_f with a pole at 0.987): Riccati's
    controller came back a plant copy to 3.4e-11, certified on the exact reduced loop at
    0.09725724, while its full loop has norm 0.09725737 (a dense sweep agrees): a false
    certificate by 1.3e-6. The controller is now returned snapped to the exact copy, whose
    full loop matches the certificate."""
    from spatial_hinf.lti import partition, ss_data
    from spatial_hinf.synthesis.certificate import disturbance_feedforward

    P, nm, nc = random_plant(377)
    pt = partition(P, nm, nc)
    di = disturbance_feedforward(pt)
    assert di is not None
    r = hinfsyn(P, nm, nc, method="riccati", gamma_tol=1e-5)
    _check_result(r, P, nm, nc)  # full-loop norm == certified gamma to 1e-7
    ak, bk, ck, dk = ss_data(r.K)
    bf = pt.B1 @ di
    af = pt.A - bf @ pt.C2
    assert np.linalg.norm(ak - af - pt.B2 @ ck) <= 1e-14 * np.linalg.norm(af)
    assert np.linalg.norm(bk - bf - pt.B2 @ dk) <= 1e-14 * np.linalg.norm(bf)


def test_stiff_loop_is_not_certified() -> None:
    """Seed 462 (continuous, D12 = 0): the Riccati design on the Tustin image came back
    with a controller pole at -6e15 and D_K = 1.3e14. Its loop's norm was "certified" at
    8.3296, while a dense sweep of the realisation gave 8.66 and the frequency responses
    of plant and controller 10.15: nothing about that loop is computable in double
    precision. Such loops now fail the certificate (pole ratio above MAX_POLE_RATIO), and
    Riccati returns 8.3527788, the LMI's value to 2e-8."""
    from spatial_hinf.synthesis.result import MAX_POLE_RATIO, Certificate

    P, nm, nc = random_plant(462)
    for r in _both_agree(P, nm, nc):
        assert r.certificate.pole_ratio is not None
        assert r.certificate.pole_ratio <= MAX_POLE_RATIO
    stiff = Certificate(-0.2, True, 8.33, 8.33, 1e-5, None, 2.3e15)
    assert stiff.stable and not stiff.evaluable and not stiff.ok


@pytest.mark.parametrize("seed", [91, 157])
def test_singular_discrete_d21_riccati(seed) -> None:
    """Discrete D12 = D21 = 0 plants with fewer disturbances than measurements (D21 of the
    bilinear image structurally rank deficient, so regularised). The regularised B1's
    rounding-level column had made the state balancing scale B by ~1e8 and the Riccati
    tests fail at every level (a SolverError before); now both methods agree within 1e-4
    (measured 28.415027 vs 28.415149, 0.5129274 vs 0.5129269)."""
    P, nm, nc = random_plant(seed)
    assert P.ninputs - nc < nm  # m1 < p2
    _both_agree(P, nm, nc)


def test_lmi_descends_below_an_optimistic_sdp_optimum() -> None:
    """Seed 414 (continuous, D12 = 0): on its Tustin image a controller verifies 3.2e-4
    below the elimination SDP's optimum (unbounded (R, S): the SDP stops above the
    infimum). The LMI method then poses the change-of-variables LMI below that verified
    norm (lmi._descend) and agrees with Riccati within 1e-4 (1.4e-5 measured; 1.2e-4 above
    it without the descent)."""
    P, nm, nc = random_plant(414)
    _both_agree(P, nm, nc)


@pytest.mark.parametrize("seed, method", [(2, "lmi"), (406, "riccati")])
def test_regular_plant_answer_is_proven_converged(seed: int, method: str) -> None:
    """Regular continuous plants: the answer is proven within gamma_tol of the optimum.
    Seed 2, LMI: the row offers the level norm / (1 + gamma_tol) to the exact Riccati test
    (before that level allowed for the norm's rounding the answer stayed feasible, 1.0006e-5
    from its bound). Seed 406, Riccati: a level whose central controller's norm equals it
    to rounding counts as achieved (the search used to stop there, 1.1e-4 above the
    optimum, with the bracket open). The bound is below the other method's answer."""
    P, nm, nc = random_plant(seed)
    tol = 1e-5
    r = hinfsyn(P, nm, nc, method=method, gamma_tol=tol)
    other = hinfsyn(P, nm, nc, method="riccati" if method == "lmi" else "lmi", gamma_tol=tol)
    assert r.status == "converged", r.report()
    assert r.gamma_lower <= r.gamma <= r.gamma_lower * (1 + tol)
    assert r.gamma_lower <= other.gamma


@pytest.mark.parametrize("seed", [54, 540])
def test_singular_continuous_lmi_homotopy(seed: int) -> None:
    """Continuous plants with ``D12 = 0`` (the infimum is not attained; near-optimal
    controllers have unbounded gain): the LMI's homotopy, each step's ``X, Y`` bounded by
    its back-off's ratio, ends at a controller that certifies on the plant and agrees with
    Riccati within 1e-4 (measured with the earlier bound ``4e2 sigma``: 6.1e-4 and 2.0e-4
    above; on seed 54 one step jumped to a controller of gain ~1e12, whose map back from
    the Tustin image lost 1e-3)."""
    P, nm, nc = random_plant(seed)
    assert not np.any(P.D[:-nm, -nc:])
    _both_agree(P, nm, nc)


@pytest.mark.slow
@pytest.mark.xfail(reason="the LMI stops 5e-4..7e-4 above Riccati on this plant (a documented "
                   "disagreement of benchmarks/results/population_old_vs_new.txt)", strict=False)
def test_singular_continuous_riccati_eps_scan() -> None:
    """Seed 90 (continuous, D12 = 0; gamma_eps - gamma_inf ~ 36 eps, gain ~ 1/eps^2): the
    eps scan with per-eps back-off certifies 1.015674 against the LMI's 1.015746 (7e-5;
    the decade scan without back-off gave 1.019058, 3.3e-3 above)."""
    P, nm, nc = random_plant(90)
    _both_agree(P, nm, nc)


# ------------------------------------------------------------------------ flexible plant
@pytest.fixture(scope="module", params=["lowpass", "1e6"])
def flexible(request):
    return request.param, *flexible_preview_plant(request.param)


def test_flexible_riccati(flexible) -> None:
    name, P, nm, nc = flexible
    assert P.nstates >= 25 and P.dt == pytest.approx(1e-4)
    r = hinfsyn(P, nm, nc, method="riccati", gamma_tol=1e-5)
    _check_result(r, P, nm, nc)


@pytest.mark.parametrize("weight", [
    "lowpass",
    pytest.param("1e6", marks=[pytest.mark.slow, pytest.mark.xfail(
        strict=False, reason="measured: Clarabel fails in every row's elimination LMI on "
        "this non-DF stand-in plant (y strictly proper) with the 1e6 weight, as before the "
        "engine's redesign (58d63fb); the wafer-stage tracking plant with that weight is "
        "solved (tests/test_synthesis_feedforward_plant.py)")]),
])
def test_flexible_lmi(weight) -> None:
    """General (non-DF) 25/27-state 10 kHz plant: the SDPs of the answering strategy solved
    to status optimal, the answer within 1e-4 of Riccati's (measured low-pass: 1.8795329
    both, about 20 s: Clarabel on 50 x 50 PSD blocks, not the < 5 s of the DF path)."""
    P, nm, nc = flexible_preview_plant(weight)
    rr = hinfsyn(P, nm, nc, method="riccati", gamma_tol=1e-5)
    r = hinfsyn(P, nm, nc, method="lmi", gamma_tol=1e-5)
    _check_result(r, P, nm, nc)
    assert [a.status for a in r.attempts if a.strategy == r.strategy][-1] == "optimal"
    assert r.gamma == pytest.approx(rr.gamma, rel=1e-4)


# ------------------------------------------------------------------------ result object
def test_result_is_frozen_and_lft_matches_control() -> None:
    P, nm, nc = random_plant(3, n=4, discrete=False, singular=False)
    r = hinfsyn(P, nm, nc, method="riccati")
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.gamma = 0.0  # type: ignore[misc]
    # our lft vs python-control's positive-feedback interconnection
    cl = lft(P, r.K, nm, nc)
    ref = control.lft(P, r.K, nc, nm) if hasattr(control, "lft") else None
    if ref is not None:
        w = 1j * np.array([0.1, 1.0, 10.0])
        assert np.allclose(cl(w), ref(w), rtol=1e-8, atol=1e-10)


def test_status_map_keeps_inaccurate() -> None:
    assert STATUS_MAP["optimal_inaccurate"][0] == "optimal_inaccurate"
    assert STATUS_MAP["optimal"] == ("optimal", True)
    assert not STATUS_MAP["infeasible"][1]


def test_solve_keeps_a_usable_answer_when_the_retry_fails() -> None:
    """lmi._solve: the low-regularisation settings give optimal_inaccurate, the retry with
    Clarabel's defaults raises: the inaccurate answer is returned, not a SolverError, with
    its variable values restored (no third solve)."""
    import cvxpy as cp

    from spatial_hinf.synthesis.lmi import _solve

    x = cp.Variable()
    calls = []

    class Flaky(cp.Problem):
        def solve(self, *args, **kwargs):
            calls.append(kwargs)
            if len(calls) == 2:
                x.value = 5.0  # a failed solve may leave any values behind
                raise cp.error.SolverError("simulated failure of the retry")
            out = super().solve(*args, **kwargs)
            self._status = cp.OPTIMAL_INACCURATE
            return out

    prob = Flaky(cp.Minimize(x), [x >= 1.0])
    status, _ = _solve(prob, "CLARABEL", "test LMI")
    assert status == "optimal_inaccurate" and x.value == pytest.approx(1.0, abs=1e-6)
    assert len(calls) == 2 and calls[0] != calls[1]


# ------------------------------------------------------------------------ assumptions
def test_check_assumptions_reports_pbh_evidence() -> None:
    a = np.diag([1.0, -2.0])
    P = control.StateSpace(a, np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([[1, 1], [1, 1.0]]),
                           np.array([[0, 1.0], [1.0, 0]]))
    rep = check_assumptions(P, 1, 1)
    assert isinstance(rep, AssumptionReport)
    assert not rep["stabilisable"].passed
    assert "1" in rep["stabilisable"].detail and "PBH residual" in rep["stabilisable"].detail
    assert rep["detectable"].passed
    assert set(rep.not_needed_by_lmi) == {"D12_full_column_rank", "D21_full_row_rank",
                                          "P12_no_axis_zeros", "P21_no_axis_zeros"}
    assert "stabilisable" in str(rep)


# ------------------------------------------------------------------------ errors
def _good_plant():
    return random_plant(3, n=3, discrete=False, singular=False)


@pytest.mark.parametrize("method", ["lmi", "riccati"])
def test_infeasible_unstabilisable(method) -> None:
    a = np.diag([1.0, -2.0])  # the unstable mode is not reachable from u
    b = np.array([[1.0, 0.0], [0.0, 1.0]])
    c = np.array([[1.0, 1.0], [1.0, 1.0]])
    d = np.array([[0.0, 1.0], [1.0, 0.0]])
    P = control.StateSpace(a, b, c, d)
    with pytest.raises(InfeasibleError, match="stabilisable"):
        hinfsyn(P, 1, 1, method=method)


@pytest.mark.parametrize("method", ["lmi", "riccati"])
def test_infeasible_undetectable(method) -> None:
    a = np.diag([1.0, -2.0])  # the unstable mode is not seen by y
    b = np.array([[1.0, 1.0], [1.0, 1.0]])
    c = np.array([[1.0, 1.0], [0.0, 1.0]])
    d = np.array([[0.0, 1.0], [1.0, 0.0]])
    P = control.StateSpace(a, b, c, d)
    with pytest.raises(InfeasibleError, match="detectable"):
        hinfsyn(P, 1, 1, method=method)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"nmeas": 0}, "nmeas: expected an integer in"),
        ({"nmeas": 99}, "nmeas: expected an integer in"),
        ({"ncon": 0}, "ncon: expected an integer in"),
        ({"ncon": 99}, "ncon: expected an integer in"),
        ({"ncon": 1.5}, "ncon: expected an integer"),
        ({"method": "newton"}, "method: expected one of"),
        ({"solver": "NOPE"}, "solver: expected one of the installed"),
        ({"gamma_tol": -1.0}, "gamma_tol"),
        ({"domain": "z"}, "domain"),
        ({"structure": "df"}, "structure: expected 'auto' or 'general'"),
    ],
)
def test_bad_arguments(kwargs, match) -> None:
    P, nm, nc = _good_plant()
    args = {"nmeas": nm, "ncon": nc}
    args.update({k: v for k, v in kwargs.items() if k in args})
    opts = {k: v for k, v in kwargs.items() if k not in args}
    with pytest.raises(InputError, match=match):
        hinfsyn(P, args["nmeas"], args["ncon"], **opts)


def test_numerical_infeasibility_is_a_solver_error(monkeypatch) -> None:
    """Past the PBH tests a stabilising controller exists: a method that finds no admissible
    level has failed numerically (measured, before a balancing fix: the Riccati iteration
    on seeded singular discrete plants 91 and 157, which the LMI solves) and says so with
    a SolverError."""
    import spatial_hinf.synthesis.strategies as st

    P, nm, nc = random_plant(0)

    def refuse(*args, **kwargs):
        raise InfeasibleError("no admissible gamma up to 1e36")

    monkeypatch.setattr(st, "STRATEGIES", tuple(
        dataclasses.replace(s, solve=refuse) if s.method == "riccati" else s
        for s in st.STRATEGIES))
    with pytest.raises(SolverError, match="PBH tests pass") as info:
        hinfsyn(P, nm, nc, method="riccati")
    assert info.value.attempts and all(a.status == "InfeasibleError"
                                       for a in info.value.attempts)
    assert hinfsyn(P, nm, nc, method="lmi").certificate.ok  # the problem is feasible


def test_bad_plant() -> None:
    with pytest.raises(InputError, match="P: expected a control.StateSpace"):
        hinfsyn(control.tf([1], [1, 1]), 1, 1)
    P, nm, nc = _good_plant()
    a = np.array(P.A)
    a[0, 0] = np.nan
    bad = control.StateSpace(a, P.B, P.C, P.D)
    with pytest.raises(InputError, match="finite"):
        hinfsyn(bad, nm, nc)
    with pytest.raises(InputError, match="nmeas"):
        check_assumptions(P, 0, nc)
    with pytest.raises(InputError, match="K: expected a controller with"):
        lft(P, np.zeros((3, 3)), nm, nc)
