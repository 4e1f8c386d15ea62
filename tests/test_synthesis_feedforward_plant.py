"""Generic ``hinfsyn`` (Riccati) on the library's main design problem.

The global preview feedforward plant (about 40 states, Ts = 1e-4, y = w, P22 = 0) is
regular in discrete time (relative-degree advance: discrete D12 full column rank), but
its bilinear-mapped continuous D12 = P12(z = -1) is ~1e-9: the bilinear Riccati path
certified ~98 against an optimum of 2.924. The discrete two-Riccati path must agree with
the independent full-information solver (DESIGN section 7: for y = w and P22 = 0 the
output-feedback optimum equals the full-information one).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import spatial_hinf.feedforward as ff
from spatial_hinf.errors import CertificateError
from spatial_hinf.plant import _rigid_feedback, coprime_factors, design_model, tracking_plant
from spatial_hinf.spatial import spatial_factor, spatial_gram
from spatial_hinf.synthesis import hinfsyn
from spatial_hinf.synthesis.norms import hinf_norm
from spatial_hinf.wafer_stage import WaferStage

Ts = 1e-4


def _plant(paper: bool = False):
    ws = WaferStage()
    mc = ws.model(6).select(inputs=range(4))
    Lt = spatial_factor(spatial_gram(lambda xy: ws.truth_shapes(xy, 9), ws.wafer,
                                     quadrature="trapezoid"))
    G = design_model(mc, Ts)
    N, M = coprime_factors(G, _rigid_feedback(mc, G))
    Wf, Wu, _ = ff._weights(None, paper, Ts)
    return tracking_plant(N, Lt, Lt[:, :1], W_f=Wf, W_e=ff._paper_We(9), tau=5, W_u=Wu)


@pytest.mark.parametrize("paper", [
    False,
    pytest.param(True, marks=pytest.mark.xfail(
        strict=True, raises=CertificateError,
        reason="known (issue 5/6 notes): with the weights realised by scipy's tf2ss (the "
               "library's fixed realisation) the discrete two-Riccati path verifies no level "
               "on the paper-weight plant and the bilinear fallback fails its certificate "
               "(claims 1.767, achieves 2.682; optimum 2.5433 by the fast path)")),
], ids=["default", "paper"])
def test_riccati_matches_full_information(paper: bool) -> None:
    P = _plant(paper)
    nw, nu = P.n_w, P.ncon
    assert P.sys.dt == Ts and nw == 1 and nu == 4
    ref = ff._FullInformation(P).solve()[1]
    t0 = time.perf_counter()
    r = hinfsyn(P.sys, 1, 4, method="riccati")
    elapsed = time.perf_counter() - t0
    assert r.certificate.ok and r.certificate.stable
    assert abs(r.gamma - ref) <= 1e-4 * ref, (r.gamma, ref)
    # independent recomputation of the closed loop's norm
    assert np.isclose(hinf_norm(r.closed_loop), r.gamma, rtol=1e-6)
    assert r.K.dt == Ts
    if r.gamma_lower is not None:
        assert r.gamma_lower <= r.gamma * (1 + 1e-9)
    assert elapsed < 10.0  # measured ~1 s (one BLAS thread)
