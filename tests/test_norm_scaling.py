"""hinf_norm is invariant under badly scaled realisations (regression, issue 5/6)."""

from __future__ import annotations

import control
import numpy as np
import pytest

from spatial_hinf.synthesis import hinf_norm


@pytest.mark.parametrize("dt", [0, 1e-4])
def test_norm_invariant_under_diagonal_similarity(dt):
    """A state scaling spanning 1e-6..1e3 must not change the norm.

    Measured before the fix: a feedforward closed loop (a controller holding a copy of
    the plant) whose norm is 3.04 came out as 234.7, because A + I was numerically
    singular in the raw coordinates and the bilinear map amplified the rounding.
    """
    rng = np.random.default_rng(7)
    n = 12
    if dt:
        A = np.diag(rng.uniform(-0.95, 0.998, n)) + 0.05 * rng.standard_normal((n, n)) / n
    else:
        A = -np.diag(rng.uniform(1, 1e3, n)) + rng.standard_normal((n, n))
    B, C, D = rng.standard_normal((n, 2)), rng.standard_normal((3, n)), np.zeros((3, 2))
    G = control.ss(A, B, C, D, dt)
    ref = hinf_norm(G)
    s = np.logspace(-6, 3, n)
    Gs = control.ss(A * s[None, :] / s[:, None], B / s[:, None], C * s[None, :], D, dt)
    assert np.isfinite(ref)
    assert hinf_norm(Gs) == pytest.approx(ref, rel=1e-7)
    # and against a dense evaluation of the frequency response
    w = np.linspace(0, np.pi if dt else 3e3, 4000)
    z = np.exp(1j * w) if dt else 1j * w
    sweep = max(np.linalg.norm(C @ np.linalg.solve(zk * np.eye(n) - A, B) + D, 2) for zk in z)
    assert sweep <= ref * (1 + 1e-9)


def test_balance_states_rounding_level_column_is_a_zero():
    """A rounding-level B column balances like an exact zero (issue 5, seeds 91 and 157).

    Measured before the fix: LAPACK's balancing gave such a column (a regularised B1's
    zero column after an orthogonal change of w) the scaling 1.3e8, and the normalisation
    by the mean input/output scaling made the states 1e-8 times too small: B ~ 1e8, C ~
    1e-8, and every Riccati test failed on a plant the LMI solves.
    """
    from spatial_hinf.lti import Partition, balance_states

    rng = np.random.default_rng(3)
    n = 4
    A = rng.standard_normal((n, n))
    B1 = np.hstack([rng.standard_normal((n, 1)), np.zeros((n, 1))])
    B2 = rng.standard_normal((n, 1))
    C1, C2 = rng.standard_normal((2, n)), rng.standard_normal((2, n))
    pt = Partition(A=A, B1=B1, B2=B2, C1=C1, C2=C2, D11=np.zeros((2, 2)), D12=np.zeros((2, 1)),
                   D21=np.zeros((2, 2)), D22=np.zeros((2, 1)), dt=0)
    _, d0 = balance_states(pt, with_scaling=True)
    B1r = B1.copy()
    B1r[:, 1] = 1e-17 * rng.standard_normal(n)
    _, d1 = balance_states(pt.replace(B1=B1r), with_scaling=True)
    np.testing.assert_allclose(d1, d0, rtol=1e-12)
    assert 1e-3 < d0.min() and d0.max() < 1e3
