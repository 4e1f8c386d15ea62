"""The problem classes of issue 14 (``tests/_problem_classes.py``) and their reference gammas
(``tests/data/reference_gammas.json``, written by ``benchmarks/reference_gammas.py``).

These test the plants and the reference data only; what ``hinfsyn`` makes of them is tested
with the engine.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import control
import numpy as np
import pytest

from spatial_hinf import check_assumptions

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fixtures_synthesis import DATA_DIR, TS  # noqa: E402
from _problem_classes import (  # noqa: E402
    CASES,
    K_VALUES,
    P_VALUES,
    Case,
    mixed_sensitivity,
    mixed_sensitivity_2x2,
    mixed_sensitivity_discrete,
)

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")  # augw's connect()

# python-control hinfsyn (SB10AD) gammas quoted in issue 14's table, k = 1 and k = 2, for
# p = 1e-3, 1e-4, 1e-5, 1e-6 (6 significant digits there)
ISSUE_TABLE = {1: (0.564761, 0.564782, 0.564784, 0.564784),
               2: (0.605885, 0.605933, 0.605938, 0.605938)}


@pytest.fixture(scope="module")
def reference() -> dict:
    return json.loads((DATA_DIR / "reference_gammas.json").read_text())


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_sizes(case: Case) -> None:
    P, nmeas, ncon = case.build()
    assert isinstance(P, control.StateSpace)
    if case.family == "mixed_sensitivity_2x2":
        shape = (4, 4, 6, 2, 2)  # G 2 states + W_S 2; [w(2); u(2)] -> [W_S e(2); W_U u(2); e(2)]
    else:
        shape = (case.params["k"] + 2, 2, 3, 1, 1)  # G 2 states + W_S k
    assert (P.nstates, P.ninputs, P.noutputs, nmeas, ncon) == shape
    assert P.dt == (TS if case.family == "mixed_sensitivity_discrete" else 0)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_assumptions_hold(case: Case) -> None:
    """Every case passes check_assumptions; a discrete plant's poles are judged as their
    bilinear images (the weight's pole 1e-10 inside the unit circle at p = 1e-6 is the
    continuous pole at -1e-6, stable)."""
    P, nmeas, ncon = case.build()
    assert not check_assumptions(P, nmeas, ncon).failures


def test_weight_pole_is_exactly_minus_p() -> None:
    """The cascade realisation keeps the integral-action pole exact (triangular ``A``),
    also for the double pole of k = 2, where a companion form resolves it only to
    ``sqrt(eps)``."""
    for p in P_VALUES:
        P, _, _ = mixed_sensitivity(2, p)
        ev = np.sort(np.linalg.eigvals(P.A).real)[::-1]
        np.testing.assert_allclose(ev[:2], [-p, -p], rtol=1e-12)


def test_augw_partition() -> None:
    """``control.augw``'s order: z = [W_S e; W_U u], v = e = w - G u; at DC the S-weight
    channel sees the plant's gain 10 times W_S(0) = 2/p."""
    p = 1e-3
    P, _, _ = mixed_sensitivity(1, p)
    d0 = np.asarray(control.evalfr(P, 0.0)).real
    np.testing.assert_allclose(d0, [[2 / p, -10 * 2 / p], [0.0, 0.2], [1.0, -10.0]],
                               rtol=1e-9)
    P2, _, _ = mixed_sensitivity_2x2(p)
    np.testing.assert_allclose(np.asarray(control.evalfr(P2, 1e6))[2:4, 2:], 0.1 * np.eye(2),
                               atol=1e-12)


@pytest.mark.parametrize("k", K_VALUES)
def test_discrete_is_the_bilinear_image(k: int) -> None:
    """``P_d(e^{j w Ts}) = P(j (2/Ts) tan(w Ts/2))``: the map that keeps the optimum."""
    P, _, _ = mixed_sensitivity(k, 1e-4)
    Pd, _, _ = mixed_sensitivity_discrete(k, 1e-4)
    for w in (1e-2, 3.0, 1e3, 2e4):
        zd = np.exp(1j * w * TS)
        wc = 2 / TS * np.tan(w * TS / 2)
        np.testing.assert_allclose(np.asarray(control.evalfr(Pd, zd)),
                                   np.asarray(control.evalfr(P, 1j * wc)), rtol=1e-6)


def test_reference_covers_every_case(reference) -> None:
    assert set(reference["cases"]) == {c.name for c in CASES}
    v = reference["meta"]["versions"]
    assert v["python-control"] and v["slycot"]


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_reference_entry_consistent(reference, case: Case) -> None:
    """Each controller stabilises, and achieves its claimed gamma or more (a norm of a
    stabilising controller is never below the optimum, which SB10AD's gamma estimates);
    a discrete case carries its continuous plant's numbers."""
    e = reference["cases"][case.name]
    assert e["closed_loop_stable"] is True
    assert e["gamma_achieved"] >= e["gamma_claimed"] * (1 - 1e-6) or "note" in e
    assert e["reference_plant"] == case.reference_case().name
    ref = reference["cases"][case.reference_case().name]
    assert e["gamma_achieved"] == ref["gamma_achieved"]


@pytest.mark.parametrize("k", K_VALUES)
def test_reference_matches_issue_table(reference, k: int) -> None:
    """The claimed gammas agree with issue 14's table to its 6 digits (both python-control
    0.10.2 + slycot; the issue's realisation of the weight may differ, its optimum cannot)."""
    for p, quoted in zip(P_VALUES, ISSUE_TABLE[k], strict=True):
        got = reference["cases"][Case("mixed_sensitivity", {"k": k, "p": p}).name]
        assert got["gamma_claimed"] == pytest.approx(quoted, abs=1.5e-6)
