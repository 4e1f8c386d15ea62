"""Feedforward synthesis benchmark (issue 6): lmi / riccati / fast, and gamma versus tau.

On the wafer-stage benchmark's 3 + 6 mode model (truth shapes over the wafer):
the default global design with each method, the literal paper weights, and the
fast path for tau = 0..10, 20, 50, 100 (issue 6, criterion 2: gamma non-increasing
in tau, tau = 100 solves). Below the relative degree (2) of the control path the
problem is singular (D12 = 0) and solved regularised ("converged_regularised",
its eps in the last column). Prints tables; ``--json`` saves them.

    python benchmarks/feedforward.py [--json out.json] [--skip-lmi]
"""

from __future__ import annotations

import argparse
import json
import time

from spatial_hinf import InputError, SpatialHinfError, WaferStage, design_global_feedforward


def _run(model, shapes, wafer, **kw):
    t0 = time.perf_counter()
    try:
        d = design_global_feedforward(model, shapes, wafer, **kw)
        return {"gamma": d.gamma, "dc_error": d.dc_error, "status": d.status,
                "certified": bool(d.certificate.ok), "time_s": time.perf_counter() - t0,
                "regularisation": d.settings.get("regularisation")}
    except (SpatialHinfError, InputError) as exc:
        return {"gamma": None, "status": f"{type(exc).__name__}: {str(exc)[:70]}",
                "certified": False, "time_s": time.perf_counter() - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json")
    parser.add_argument("--skip-lmi", action="store_true")
    args = parser.parse_args()
    ws = WaferStage()
    model = ws.model(6).select(inputs=range(4))

    def shapes(xy):
        return ws.truth_shapes(xy, 9)

    out: dict = {"methods": [], "tau": []}
    print(f"{'weights':<8} {'method':<8} {'gamma':>12} {'dc_error':>10} {'cert':>5} "
          f"{'time [s]':>9}  status")
    for paper in (False, True):
        for method in ("fast", "riccati", "lmi"):
            if method == "lmi" and args.skip_lmi:
                continue
            r = _run(model, shapes, ws.wafer, method=method, paper_weights=paper)
            r.update(method=method, paper_weights=paper)
            out["methods"].append(r)
            g = "-" if r["gamma"] is None else f"{r['gamma']:.8g}"
            dc = "-" if r.get("dc_error") is None else f"{r['dc_error']:.2e}"
            print(f"{'paper' if paper else 'default':<8} {method:<8} {g:>12} {dc:>10} "
                  f"{'yes' if r['certified'] else 'no':>5} {r['time_s']:>9.2f}  {r['status']}",
                  flush=True)
    print(f"\n{'tau':>4} {'gamma (fast)':>16} {'cert':>5} {'time [s]':>9}  status")
    prev = None
    for tau in (*range(11), 20, 50, 100):
        r = _run(model, shapes, ws.wafer, tau=tau)
        r["tau"] = tau
        # issue 6, criterion 2: no rise beyond 1e-9 relative (the tests' tolerance)
        r["non_increasing"] = None if r["gamma"] is None or prev is None else bool(
            r["gamma"] <= prev * (1 + 1e-9))
        prev = r["gamma"] if r["gamma"] is not None else prev
        out["tau"].append(r)
        g = "-" if r["gamma"] is None else f"{r['gamma']:.11g}"
        eps = "" if r.get("regularisation") is None else f"  eps {r['regularisation']:.1e}"
        print(f"{tau:>4} {g:>16} {'yes' if r['certified'] else 'no':>5} "
              f"{r['time_s']:>9.2f}  {r['status']}{eps}", flush=True)
    flags = [r["non_increasing"] for r in out["tau"] if r["non_increasing"] is not None]
    print(f"gamma non-increasing in tau (rel. 1e-9): {all(flags)}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
