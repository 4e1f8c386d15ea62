"""Benchmark of the H-infinity synthesis back-ends, side by side.

Run ``python benchmarks/solvers.py [--json out.json] [--lmi-max-order 40]``.

For each plant (SB10DD example, seeded random plants of order 5-60, the library's wafer-stage
preview tracking plant at 10 kHz with the paper's low-pass and with the 1e6-span default
reference weight (issue 5, criteria 4-5; disturbance feedforward, so the LMI uses one
Lyapunov matrix), and a general 10 kHz flexible stand-in plant with strictly proper
measurement and its 1e6-weight variant) the table gives the certified gamma (the
independently recomputed closed-loop norm), whether the controller was certified, the
status and the wall time for: LMI + Clarabel, LMI + SCS, Riccati, SLICOT SB10DD (slycot)
with a gamma bisection whose controllers are verified by ``hinf_norm`` (discrete plants),
and python-control ``hinfsyn`` (continuous plants; SB10AD). Every foreign controller is
verified with our own norm; a wrong one is reported as such.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # the 2-core CI box thrashes with threaded LAPACK

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _fixtures_synthesis import (  # noqa: E402
    flexible_preview_plant,
    random_plant,
    sb10dd_example,
    wafer_tracking_plant,
)

from spatial_hinf.synthesis import hinf_norm, hinfsyn, lft  # noqa: E402


def _verify(P, K, nmeas, ncon):
    cl = lft(P, K, nmeas, ncon)
    return hinf_norm(cl)


def run_ours(P, nmeas, ncon, method, solver=None):
    t0 = time.perf_counter()
    try:
        kw = {"solver": solver} if solver else {}
        r = hinfsyn(P, nmeas, ncon, method=method, gamma_tol=1e-5, **kw)
        return {"gamma": r.gamma, "certified": True, "status": r.status,
                "time": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 - the benchmark reports every failure
        return {"gamma": None, "certified": False,
                "status": f"{type(exc).__name__}: {str(exc)[:60]}",
                "time": time.perf_counter() - t0}


def run_sb10dd(P, nmeas, ncon, steps: int = 40):
    """Gamma bisection with slycot.sb10dd; every controller verified with hinf_norm."""
    try:
        from slycot import sb10dd
    except ImportError:
        return {"gamma": None, "certified": False, "status": "slycot missing", "time": 0.0}
    a, b, c, d = (np.asarray(x, dtype=float) for x in (P.A, P.B, P.C, P.D))
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    t0 = time.perf_counter()
    lo, hi = 0.0, None
    g = 1.0
    wrong = 0
    best = None

    def attempt(gam):
        nonlocal wrong
        try:
            out = sb10dd(n, m, p, ncon, nmeas, gam, a, b, c, d)
            ak, bk, ck, dk = out[1:5]  # (gamma, AK, BK, CK, DK, X, Z, rcond)
        except Exception:  # noqa: BLE001 - slycot raises on INFO != 0
            return None
        K = control.StateSpace(ak, bk, ck, dk, P.dt)
        h = _verify(P, K, nmeas, ncon)
        if not np.isfinite(h) or h > gam * (1 + 1e-6):
            wrong += 1  # INFO = 0 but destabilising / above the bound
            return None
        return h

    for _ in range(60):
        h = attempt(g)
        if h is not None:
            hi, best = g, h
            break
        lo = g
        g *= 2.0
    if hi is None:
        return {"gamma": None, "certified": False, "status": "no admissible gamma",
                "time": time.perf_counter() - t0, "wrong_controllers": wrong}
    for _ in range(steps):
        if lo > 0 and hi / lo - 1 < 1e-5:
            break
        mid = np.sqrt(lo * hi) if lo > 0 else hi / 2
        h = attempt(mid)
        if h is None:
            lo = mid
        else:
            hi, best = mid, h
    return {"gamma": best, "certified": True,
            "status": f"ok ({wrong} INFO=0 controllers failed verification)",
            "time": time.perf_counter() - t0, "wrong_controllers": wrong}


def run_control(P, nmeas, ncon):
    t0 = time.perf_counter()
    try:
        K, _, gam, _ = control.hinfsyn(P, nmeas, ncon)
        h = _verify(P, K, nmeas, ncon)
        ok = bool(np.isfinite(h) and h <= gam * (1 + 1e-6))
        return {"gamma": h, "certified": ok, "status": f"claimed {float(gam):.6g}",
                "time": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001
        return {"gamma": None, "certified": False,
                "status": f"{type(exc).__name__}: {str(exc)[:60]}",
                "time": time.perf_counter() - t0}


def cases(orders):
    yield "SB10DD example (n=6, discrete)", *sb10dd_example()
    for k, n in enumerate(orders):
        for disc in (False, True):
            P, nm, nc = random_plant(1000 + k, n=n, discrete=disc, singular=False)
            yield f"random n={n} {'disc' if disc else 'cont'}", P, nm, nc
    for weight in ("lowpass", "1e6"):
        G, nm, nc = wafer_tracking_plant(weight)
        yield f"wafer tracking 10 kHz, {weight} (n={G.sys.nstates}, DF)", G.sys, nm, nc
    P, nm, nc = flexible_preview_plant("lowpass")
    yield f"flexible stand-in 10 kHz (n={P.nstates})", P, nm, nc
    P, nm, nc = flexible_preview_plant("1e6")
    yield f"flexible stand-in, 1e6 weight (n={P.nstates})", P, nm, nc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--orders", type=int, nargs="*", default=[5, 10, 20, 60])
    ap.add_argument("--lmi-max-order", type=int, default=40,
                    help="skip LMI+Clarabel above this order (cost grows like n^6)")
    ap.add_argument("--scs-max-order", type=int, default=10,
                    help="skip LMI+SCS above this order (measured 177 s at n = 20)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    rows = []
    header = f"{'plant':44s} {'back-end':16s} {'gamma':>14s} {'cert':>5s} {'time/s':>8s}  status"
    print(header)
    print("-" * len(header))
    for name, P, nm, nc in cases(args.orders):
        backends = []
        if P.nstates <= args.lmi_max_order:
            backends.append(("LMI+Clarabel", run_ours, ("lmi", "CLARABEL")))
        if P.nstates <= args.scs_max_order:
            backends.append(("LMI+SCS", run_ours, ("lmi", "SCS")))
        backends.append(("Riccati", run_ours, ("riccati",)))
        if P.dt:
            backends.append(("slycot sb10dd", run_sb10dd, ()))
        else:
            backends.append(("control.hinfsyn", run_control, ()))
        for bname, fn, extra in backends:
            res = fn(P, nm, nc, *extra)
            res.update(plant=name, backend=bname, n=P.nstates)
            rows.append(res)
            g = "-" if res["gamma"] is None else f"{res['gamma']:.8g}"
            print(f"{name:44s} {bname:16s} {g:>14s} {'yes' if res['certified'] else 'no':>5s} "
                  f"{res['time']:8.3f}  {res['status']}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
