"""The synthesis engine's parts on their own: reductions, search, options, layering.

Each reduction is exact (or says it is not): for a controller ``K~`` of the reduced plant,
``F_l(P, invert(K~))`` has the same norm as ``F_l(apply(P), K~)`` times the level factor.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import control
import numpy as np
import pytest

import spatial_hinf
from spatial_hinf.errors import InputError, SolverError
from spatial_hinf.lti import copy_error_loop, lft, make_ss, partition
from spatial_hinf.synthesis import SynthesisOptions, hinf_norm, hinfsyn
from spatial_hinf.synthesis.reductions import (
    Balance,
    Bilinear,
    Chain,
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
from spatial_hinf.synthesis.search import LevelOutcome, verified_search

PKG = Path(spatial_hinf.__file__).resolve().parent


def _plant(seed: int, discrete: bool, d22: bool = True):
    """A random regular plant with a D22 term and a (stable) random controller for it."""
    rng = np.random.default_rng(seed)
    n, m1, m2, p1, p2 = 4, 2, 1, 2, 1
    a = rng.standard_normal((n, n))
    a = a / (1.2 * np.max(np.abs(np.linalg.eigvals(a)))) if discrete else a - 4 * np.eye(n)
    b = rng.standard_normal((n, m1 + m2))
    c = rng.standard_normal((p1 + p2, n))
    d = 0.3 * rng.standard_normal((p1 + p2, m1 + m2))
    if not d22:
        d[p1:, m1:] = 0.0
    P = control.StateSpace(a, b, c, d, 0.01 if discrete else 0)
    ak = -0.5 * np.eye(2) if not discrete else 0.3 * np.eye(2)
    k = (ak, 0.1 * rng.standard_normal((2, p2)), 0.1 * rng.standard_normal((m2, 2)),
         0.05 * rng.standard_normal((m2, p2)))
    return P, p2, m2, k


def _norm(pt, k) -> float:
    P = pt.to_ss()
    return hinf_norm(lft(P, make_ss(*k, P.dt), pt.C2.shape[0], pt.B2.shape[1]))


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("make", [RemoveD22, Balance, Whiten, lambda: ScaleZ(3.7),
                                  "normalise", "frequency", "domain"],
                         ids=["D22", "balance", "whiten", "scale-z", "normalise",
                              "frequency", "domain"])
def test_reduction_is_exact(make, discrete) -> None:
    """``||F_l(P, invert(K~))|| = level_factor ||F_l(apply(P), K~)||`` to 1e-9."""
    P, nm, nc, k = _plant(3, discrete)
    pt = partition(P, nm, nc)
    chain = Chain()
    if make == "normalise":
        red = chain.apply(pt, RemoveD22(), NormaliseD())
        assert np.allclose(red.D12, np.vstack([np.zeros((1, 1)), np.eye(1)]), atol=1e-12)
    elif make == "frequency":
        if discrete:
            pytest.skip("frequency scaling is a continuous-time reduction")
        red = chain.apply(pt, FrequencyScale())
    elif make == "domain":
        r = Bilinear(2.0 / P.dt) if discrete else Tustin(tustin_scale(pt.A))
        red = chain.apply(pt, r)
        assert red.discrete != pt.discrete
    else:
        red = chain.apply(pt, make())
    kb = chain.invert(k)
    assert chain.exact
    assert _norm(pt, kb) == pytest.approx(chain.level_factor * _norm(red, k), rel=1e-9)


def test_regularisation_says_it_is_an_approximation_and_bounds_from_above() -> None:
    """Extra outputs ``eps u`` and inputs ``eps w_y`` can only raise the loop's norm."""
    P, nm, nc, k = _plant(5, False, d22=False)
    pt = partition(P, nm, nc)
    chain = Chain()
    red = chain.apply(pt, Regularise(1e-2, True, True))
    assert not chain.exact and red.D12.shape[0] == pt.D12.shape[0] + 1
    assert _norm(red, k) >= _norm(pt, chain.invert(k)) * (1 - 1e-12)


def test_gramian_coordinates_are_exact_and_balance_the_loop() -> None:
    P, nm, nc, k = _plant(7, False, d22=False)
    pt = partition(P, nm, nc)
    t = gramian_coordinates(pt, k)
    assert t is not None
    chain = Chain()
    red = chain.apply(pt, t)
    assert _norm(pt, chain.invert(k)) == pytest.approx(_norm(red, k), rel=1e-9)


def test_results_do_not_depend_on_the_realisation() -> None:
    """A diagonal state scaling of the plant (an exact change of coordinates) leaves the
    certified gamma unchanged within gamma_tol, both methods."""
    P, nm, nc, _ = _plant(11, False)
    d = np.diag(10.0 ** np.array([-3.0, -1.0, 1.0, 3.0]))
    di = np.linalg.inv(d)
    Ps = control.StateSpace(di @ P.A @ d, di @ P.B, P.C @ d, P.D, 0)
    for method in ("riccati", "lmi"):
        g1 = hinfsyn(P, nm, nc, method=method).gamma
        g2 = hinfsyn(Ps, nm, nc, method=method).gamma
        assert g2 == pytest.approx(g1, rel=2e-4)


@pytest.mark.parametrize("discrete", [False, True])
def test_copy_error_loop_is_the_full_loop(discrete) -> None:
    """``copy_error_loop`` is an exact similarity of F_l(P, K) for any controller of the
    plant's order: the same frequency response (here a random controller, no copy)."""
    P, nm, nc, _ = _plant(7, discrete, d22=False)
    pt = partition(P, nm, nc)
    rng = np.random.default_rng(1)
    n, m2, p2 = pt.n, pt.B2.shape[1], pt.C2.shape[0]
    k = (0.2 * rng.standard_normal((n, n)) - (0 if discrete else 3) * np.eye(n),
         rng.standard_normal((n, p2)), rng.standard_normal((m2, n)),
         rng.standard_normal((m2, p2)))
    full = lft(P, make_ss(*k, P.dt), nm, nc)
    a, b, c, d = copy_error_loop(pt, *k)
    for w in (0.0, 0.3, 2.0):
        z = np.exp(1j * w * P.dt) if discrete else 1j * w
        want = full(z)
        got = c @ np.linalg.solve(z * np.eye(a.shape[0]) - a, b) + d
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)


def test_search_brackets_and_never_trusts_an_acceptance() -> None:
    """A level counts only with a certified norm at most the level; rejections are lower
    bounds; the optimum of a monotone model problem is found to tol."""
    opt = 2.5

    def evaluate(g: float) -> LevelOutcome:
        if g < opt:
            return LevelOutcome(None, np.inf, True, "below")
        return LevelOutcome(("K", g), opt + 0.1 * (g - opt), False)

    res = verified_search(evaluate, 100.0, tol=1e-6, max_levels=80)
    assert res.lower <= opt <= res.norm <= opt * (1 + 1e-6)
    # a test that passes below the optimum with a controller that does not achieve it
    # (a numerically false acceptance) moves nothing
    def lying(g: float) -> LevelOutcome:
        if g < opt:
            return LevelOutcome(("K", g), np.inf, False, "not certified")
        return LevelOutcome(("K", g), g, False)

    res = verified_search(lying, 100.0, tol=1e-6, max_levels=80)
    assert res.lower is None and opt <= res.norm <= opt * (1 + 1e-6)


def test_search_counts_a_norm_equal_to_its_level_as_achieved() -> None:
    """A central controller built near the optimum has a norm equal to its level up to the
    norm's rounding (hinf_norm's upper bound lies up to 2e-9 above): such a level is
    achieved, so the bisection goes on below it instead of stopping there."""
    opt = 23.53

    def evaluate(g: float) -> LevelOutcome:
        if g < opt:
            return LevelOutcome(None, np.inf, True, "below")
        return LevelOutcome(("K", g), g * (1.0 + 1.5e-9), False)

    res = verified_search(evaluate, 4.0, tol=1e-6, max_levels=80)
    assert res.lower <= opt <= res.norm <= opt * (1 + 1.1e-6)


def test_search_discards_a_rejection_that_a_certified_norm_disproves() -> None:
    """A level test that fails numerically above the optimum (here on [1.2, 1.3), which
    the bisection's first level hits) is disproved as soon as a controller certifies below
    that level: it is neither the bisection's lower end nor a lower bound, and the search
    goes on to the optimum (before, it stopped 16 % above it, at 1.158)."""
    opt = 1.0

    def evaluate(g: float) -> LevelOutcome:
        if g < opt or 1.2 <= g < 1.3:
            return LevelOutcome(None, np.inf, True, "rejected")
        return LevelOutcome(("K", g), opt + 0.5 * (g - opt), False)

    res = verified_search(evaluate, 4.0, tol=1e-6, max_levels=80)
    assert 1.2 <= max(res.rejected) < 1.3  # the false rejection was evaluated
    assert opt <= res.norm <= opt * (1 + 1e-6)
    assert res.lower <= opt


def test_tighter_search_extends_the_looser_one() -> None:
    """The level sequence does not depend on tol: a tighter search never ends worse."""
    seen: dict[float, list[float]] = {}

    def make(tol):
        seen[tol] = []

        def evaluate(g):
            seen[tol].append(g)
            ok = g >= 1.2345
            return LevelOutcome(("K",), g if ok else np.inf, not ok)

        return verified_search(evaluate, 7.0, tol=tol, max_levels=60)

    a, b = make(1e-3), make(1e-7)
    assert seen[1e-7][: len(seen[1e-3])] == seen[1e-3]
    assert b.norm <= a.norm


@pytest.mark.parametrize("kw, match", [
    ({"gamma_tol": 0.0}, "gamma_tol"), ({"gamma_tol": float("nan")}, "gamma_tol"),
    ({"max_levels": 0}, "max_levels"), ({"max_attempts": 1.5}, "max_attempts"),
    ({"time_budget": -1.0}, "time_budget"), ({"method": "hinf"}, "method"),
    ({"domain": "z"}, "domain"), ({"structure": "df"}, "structure"),
    ({"psd_rtol": 2.0}, "psd_rtol"), ({"cert_tol": 0.0}, "cert_tol"),
    ({"lmi_bound_rtol": -1e-3}, "lmi_bound_rtol"), ({"max_pole_ratio": 0.5}, "max_pole_ratio"),
])
def test_options_refuse_bad_values(kw, match) -> None:
    with pytest.raises(InputError, match=match):
        SynthesisOptions(**kw)


def test_options_and_keywords() -> None:
    """Keywords override the options object; a wrong ``options`` type is refused."""
    P, nm, nc, _ = _plant(2, False)
    r = hinfsyn(P, nm, nc, method="riccati",
                options=SynthesisOptions(method="lmi", gamma_tol=1e-3))
    assert r.method == "riccati"
    with pytest.raises(InputError, match="options"):
        hinfsyn(P, nm, nc, options={"gamma_tol": 1e-3})


def test_failure_carries_the_attempts() -> None:
    """A budget of zero seconds starts no strategy: a SolverError with its attempts."""
    P, nm, nc, _ = _plant(2, False)
    with pytest.raises(SolverError, match="no strategy") as info:
        hinfsyn(P, nm, nc, options=SynthesisOptions(time_budget=1e-12, max_attempts=1,
                                                    method="riccati", max_levels=1))
    assert isinstance(info.value.attempts, tuple)


def test_report_lists_every_attempt() -> None:
    P, nm, nc, _ = _plant(4, True)
    r = hinfsyn(P, nm, nc, method="riccati")
    text = r.report()
    assert r.attempts and all(a.strategy in text for a in r.attempts)
    assert r.strategy in {a.strategy for a in r.attempts}


# ------------------------------------------------------------------------ layering
def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """``(module, names, level)`` of every ``from ... import ...`` in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            out.append((node.module or "", [a.name for a in node.names], node.level))
        elif isinstance(node, ast.Import):
            out.extend((a.name, [], 0) for a in node.names)
    return out


def test_no_module_imports_private_names() -> None:
    """Across the package no module imports another module's ``_private`` names."""
    bad = []
    for path in PKG.rglob("*.py"):
        for mod, names, _ in _imports(path):
            # (private *modules* such as _validate are the package's internals; a
            # module's private *names* are its own)
            bad += [f"{path.name}: {mod}.{n}" for n in names
                    if n.startswith("_") and n != "__version__"]
    assert not bad, bad


def test_synthesis_is_below_the_design_code() -> None:
    """``synthesis/`` imports nothing from plant, feedforward or simulation."""
    bad = []
    for path in (PKG / "synthesis").glob("*.py"):
        for mod, _, level in _imports(path):
            top = mod.split(".")[0] if level >= 2 or mod.startswith("spatial_hinf") else ""
            if any(x in mod for x in ("plant", "feedforward", "simulation", "wafer_stage")):
                bad.append(f"{path.name}: {mod} ({top})")
    assert not bad, bad


def _textbook_brl(pt, x, g: float, discrete: bool, which: str) -> np.ndarray:
    """The bounded-real-lemma matrix of the elimination LMI in ``R`` or ``S``, written out
    block by block as in Gahinet & Apkarian (1994), Thm. 4.3 (discrete: its discrete form)."""
    a, b1, c1, d11 = pt.A, pt.B1, pt.C1, pt.D11
    m1, p1 = b1.shape[1], c1.shape[0]
    if which == "R":
        top = (a @ x @ a.T - x, a @ x @ c1.T) if discrete else (a @ x + x @ a.T, x @ c1.T)
        mid = c1 @ x @ c1.T if discrete else 0.0 * np.eye(p1)
        return np.block([[top[0], top[1], b1], [top[1].T, mid - g * np.eye(p1), d11],
                         [b1.T, d11.T, -g * np.eye(m1)]])
    top = (a.T @ x @ a - x, a.T @ x @ b1) if discrete else (a.T @ x + x @ a, x @ b1)
    mid = b1.T @ x @ b1 if discrete else 0.0 * np.eye(m1)
    return np.block([[top[0], top[1], c1.T], [top[1].T, mid - g * np.eye(m1), d11.T],
                     [c1, d11, -g * np.eye(p1)]])


@pytest.mark.parametrize("discrete", [False, True])
def test_elimination_map_is_the_textbook_lmi(discrete) -> None:
    """The affine data ``(K, C, G)`` the elimination LMIs are compiled with reproduce the
    kernel congruence ``W^T M(X, g) W`` of the block formulas for any ``X`` and ``g``."""
    from spatial_hinf.synthesis import lmi

    P, nmeas, ncon, _ = _plant(3, discrete, d22=False)
    pt = partition(P, nmeas, ncon)
    rng = np.random.default_rng(0)
    x = rng.standard_normal((pt.n, pt.n))
    x, g = x + x.T, 1.7
    kernels = (lmi._null(np.hstack([pt.B2.T, pt.D12.T])), lmi._null(np.hstack([pt.C2, pt.D21])))
    for which, ker, (k, gm, f) in zip("RS", kernels, lmi._brl_blocks(pt, discrete, False),
                                      strict=True):
        q = pt.dims[0 if which == "R" else 2]
        w = np.block([[ker, np.zeros((ker.shape[0], q))], [np.zeros((q, ker.shape[1])), np.eye(q)]])
        want = w.T @ _textbook_brl(pt, x, g, discrete, which) @ w
        lead = (k @ x.reshape(-1, order="F")).reshape(gm.shape, order="F") + g * gm
        got = np.block([[lead, f], [f.T, -g * np.eye(q)]])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


def test_compiled_lmis_carry_no_state_between_plants() -> None:
    """An LMI compiled once per shape gives a plant the same answer whether or not another
    plant of that shape was solved before it (only the parameter values change)."""
    from spatial_hinf.synthesis import lmi

    pts = [partition(_plant(s, False, d22=False)[0], 1, 1) for s in (4, 5)]

    def answers(pt):
        r, s, g, _, _ = lmi._elimination(pt, "CLARABEL", None, 1e-9)
        out = lmi._cov_controller(pt, "CLARABEL", 1.01 * g, 1e4)
        return np.concatenate([r.ravel(), s.ravel(), [g, out[4]], out[7].ravel()])

    lmi._elimination_problem.cache_clear()
    lmi._cov_problem.cache_clear()
    fresh = answers(pts[1])
    answers(pts[0])
    np.testing.assert_array_equal(answers(pts[1]), fresh)


def test_an_answer_does_not_depend_on_what_was_solved_before() -> None:
    """hinfsyn gives a plant the same answer fresh and after another plant whose LMIs have
    the same shapes (cvxpy's default warm start kept a compiled problem's last Clarabel
    solver, and its settings, for the next plant's data: measured on this pair, LMI
    0.6059759 fresh and 2.9852544 after the other)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _problem_classes import CASES

    from spatial_hinf.synthesis import lmi

    by = {c.name: c for c in CASES}
    first = by["mixed_sensitivity_discrete(k=2, p=0.001)"].build()
    plant = by["mixed_sensitivity_discrete(k=2, p=1e-06)"].build()
    gammas = []
    for before in ((), (first,)):
        lmi._elimination_problem.cache_clear()
        lmi._cov_problem.cache_clear()
        for other in before:
            hinfsyn(*other, method="lmi")
        gammas.append(hinfsyn(*plant, method="lmi").gamma)
    assert gammas[1] == gammas[0]


def test_compiled_lmis_are_not_shared_between_threads() -> None:
    """Two threads solving plants of one shape at once get the answers each gets alone
    (a compiled problem's parameter values are its state)."""
    from concurrent.futures import ThreadPoolExecutor

    from spatial_hinf.synthesis import lmi

    pts = [partition(_plant(s, False, d22=False)[0], 1, 1) for s in (4, 5)]

    def level(pt):
        return lmi._elimination(pt, "CLARABEL", None, 1e-9)[2]

    alone = [level(pt) for pt in pts]
    with ThreadPoolExecutor(2) as pool:
        together = list(pool.map(level, pts * 3))
    np.testing.assert_array_equal(together, alone * 3)


def test_time_budget_ends_the_sdps() -> None:
    """Past the deadline no SDP starts (the budget binds inside a strategy, not only
    between strategies): every LMI attempt fails naming the time budget, and the
    SolverError carries those attempts."""
    import time

    from spatial_hinf.synthesis import lmi

    P, nm, nc, _ = _plant(4, False, d22=False)
    with lmi.sdp_deadline(time.perf_counter()):
        with pytest.raises(SolverError, match="time budget"):
            lmi.lmi_continuous(partition(P, nm, nc))
        with pytest.raises(SolverError) as info:
            hinfsyn(P, nm, nc, method="lmi")
    assert info.value.attempts
    assert all("time budget" in a.message for a in info.value.attempts)
    assert hinfsyn(P, nm, nc, method="lmi").gamma > 0.0  # the deadline ended with the block


def test_certificate_falls_back_to_the_next_verified_controller() -> None:
    """A candidate whose answer the certificate rejects is not lost when the solver
    verified other controllers: the lowest one that passes is kept, and the attempt's
    message says how many were rejected before it."""
    from spatial_hinf.lti import ss_data
    from spatial_hinf.synthesis.strategies import Candidate, _certify_first

    P, nm, nc, _ = _plant(2, False)
    r = hinfsyn(P, nm, nc, method="riccati")
    k = ss_data(r.K)
    cand = Candidate(k, 0.9 * r.gamma, None, None, "optimal", 1, (),
                     others=((k, r.gamma * (1 + 1e-9)),))
    _, _, cert, claimed, why = _certify_first(P, nm, nc, cand, SynthesisOptions())
    assert cert.ok and claimed == r.gamma * (1 + 1e-9)
    assert cert.norm == pytest.approx(r.gamma, rel=1e-9)
    assert why.startswith("1 lower controller(s) rejected")
    alone = Candidate(k, 0.9 * r.gamma, None, None, "optimal", 1, ())
    assert not _certify_first(P, nm, nc, alone, SynthesisOptions())[2].ok
