"""Regenerate ``tests/data/reference_gammas.json``: python-control's gammas for the problem
classes of ``tests/_problem_classes.py`` (issue 14).

    python benchmarks/reference_gammas.py [--out tests/data/reference_gammas.json]

For every case, :func:`control.hinfsyn` (SLICOT SB10AD through slycot) designs a controller
on the case's continuous plant; the JSON keeps the gamma SB10AD claims and the norm its
controller achieves, ``||F_l(P, K)||_inf`` recomputed by :func:`spatial_hinf.hinf_norm`
(with :func:`spatial_hinf.synthesis.lft`; ``population.closed_loop_norm``), with the closed
loop's stability from its eigenvalues. SB10AD is continuous-only, so a discrete (bilinear)
case gets its continuous plant's values: the bilinear map takes the imaginary axis onto the
unit circle and the left half-plane into the disc, for plant and controller alike, so the
optimal gamma and every controller's norm are the same. The controller's own bilinear image
closed around the discrete plant is stored too (``gamma_achieved_discrete``): it equals
``gamma_achieved`` in exact arithmetic, and where it does not, the controller is too stiff
to carry over (SB10AD's near-optimal controllers of the k = 2 family have a pole near -1e9
rad/s, which the map sends to within 1e-5 of z = -1, beside loop poles within 1e-10 of z =
1). ``pole_span``, the closed loop's largest over its smallest pole modulus, is stored too: the
accuracy of any norm of so stiff a loop degrades with it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # small problems on a shared 2-core box

import control  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _problem_classes import CASES, Case  # noqa: E402
from population import closed_loop_norm  # noqa: E402

import spatial_hinf  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "reference_gammas.json"


def achieved(P: control.StateSpace, K: control.StateSpace, nmeas: int,
             ncon: int) -> tuple[float, bool, float]:
    """``(||F_l(P, K)||_inf, closed loop stable, pole span)``; the norm is ``inf`` if the
    loop is unstable, the span is ``max |pole| / min |pole|`` (continuous loops)."""
    norm, stable, ev = closed_loop_norm(P, K, nmeas, ncon)
    span = float(np.max(np.abs(ev)) / np.min(np.abs(ev))) if not P.dt else float("nan")
    return norm, stable, span


def reference(case: Case) -> dict[str, Any]:
    """python-control's design on ``case``'s continuous plant, verified.

    Returns
    -------
    dict
        ``gamma_claimed`` (SB10AD's), ``gamma_achieved`` (recomputed), ``closed_loop_stable``,
        ``reference_plant`` (the continuous case's name), ``nstates``, ``seconds``, and for
        a discrete case ``gamma_achieved_discrete``.
    """
    ref = case.reference_case()
    P, nmeas, ncon = ref.build()
    t0 = time.perf_counter()
    K, _, gam, _ = control.hinfsyn(P, nmeas, ncon)
    seconds = time.perf_counter() - t0
    norm, stable, span = achieved(P, K, nmeas, ncon)
    entry: dict[str, Any] = {
        "family": case.family, "params": case.params, "reference_plant": ref.name,
        "nstates": P.nstates, "gamma_claimed": float(gam), "gamma_achieved": norm,
        "closed_loop_stable": stable, "pole_span": span, "seconds": seconds,
    }
    if ref is not case:
        Pd, nmeas, ncon = case.build()
        Kd = control.sample_system(K, Pd.dt, method="bilinear")
        entry["gamma_achieved_discrete"], entry["closed_loop_stable_discrete"], _ = achieved(
            Pd, Kd, nmeas, ncon)
    if norm < gam * (1 - 1e-6):
        # SB10AD's gamma is a level at which its Riccati tests passed, not the norm: the
        # achieved norm may be a little above it (issue 14, k = 2, p = 1e-6) but never below
        entry["note"] = "achieved norm below the claimed gamma"
    return entry


def versions() -> dict[str, str]:
    """Versions of the packages the numbers depend on."""
    import scipy
    import slycot

    return {"python-control": control.__version__, "slycot": slycot.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__,
            "spatial_hinf": getattr(spatial_hinf, "__version__", "?"),
            "spatial_hinf_path": str(Path(spatial_hinf.__file__).resolve().parent)}


def main(argv: list[str] | None = None) -> int:
    """Compute every case of :data:`CASES` and write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # python-control's connect() deprecation, on every plant
    cases = {}
    print(f"{'case':44s} {'claimed':>12s} {'achieved':>12s} {'stable':>6s} {'span':>8s} "
          f"{'discrete':>12s}")
    for case in CASES:
        e = cases[case.name] = reference(case)
        print(f"{case.name:44s} {e['gamma_claimed']:12.7f} {e['gamma_achieved']:12.7f} "
              f"{e['closed_loop_stable']!s:>6s} {e['pole_span']:8.1e} "
              f"{e.get('gamma_achieved_discrete', float('nan')):12.7f}", flush=True)
    data = {
        "meta": {
            "what": "python-control hinfsyn (SLICOT SB10AD via slycot) on the problem classes "
                    "of tests/_problem_classes.py; gamma_achieved = spatial_hinf.hinf_norm("
                    "lft(P, K)); discrete cases use their continuous plant (bilinear map: "
                    "same optimum)",
            "generated_by": "benchmarks/reference_gammas.py",
            "generated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "versions": versions(),
        },
        "cases": cases,
    }
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
