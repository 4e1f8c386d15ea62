"""Limits of the layout vs every design on the truth, seeds 0-9 at two noise levels (issue 16).

For each case: :func:`spatial_hinf.simulation.run_study` (4 actuators), then a
check that every limit is at or below the matching figure of every design
(local, global, trajectory-aware), that the limits' optimal forces reproduce
their claims in an independent simulation, and the trajectory-aware design's
ratio to the global one with what limits it.

    python benchmarks/limits.py [--seeds 0-9] [--noise 0.01 0.03] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

from spatial_hinf.simulation import run_study

FIGS = ("peak_ez", "peak_wafer_rms", "rms_wafer")


def _row(m: dict) -> dict:
    designs = ("local", "global", "trajectory")
    ok = all(m[f"limit_{c}"] <= m[d][c] * (1 + 1e-5) + 1e-15 for c in FIGS for d in designs)
    reproduced = max(m["limits"][c]["residual"] / max(m["limits"][c]["value"], 1e-12)
                     for c in FIGS)
    return {"seed": m["seed"], "noise": m["noise"], "bounds_hold": ok,
            "max_rel_reproduction_error": reproduced,
            **{f"{d}_{c}": m[d][c] for d in designs for c in FIGS},
            **{f"limit_{c}": m[f"limit_{c}"] for c in FIGS},
            **{f"solve_{c}_s": m["limits"][c]["solve_time_s"] for c in FIGS},
            "traj_ratio": m["ratio_trajectory_global_peak_ez"],
            "traj_peak_force": m["trajectory"]["peak_force"],
            "traj_force_limit": m["trajectory_design"]["force_limit"],
            "traj_wafer_vs_local": m["trajectory"]["rms_wafer"] / m["local"]["rms_wafer"],
            "diag_exact_model_peak_ez": m["trajectory_diagnosis"]["exact_model"]["peak_ez"],
            "diag_exact_residual_peak_ez": m["trajectory_diagnosis"]["exact_residual"]["peak_ez"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9", help="range a-b (default 0-9)")
    parser.add_argument("--noise", type=float, nargs="+", default=[0.01, 0.03])
    parser.add_argument("--json", help="write the rows as JSON")
    args = parser.parse_args()
    a, b = (int(x) for x in args.seeds.split("-"))
    rows = []
    print(f"{'seed':>4} {'noise':>5} | {'peak e_z: loc':>13} {'glob':>9} {'traj':>9} "
          f"{'limit':>8} | "
          f"{'pk wRMS: glob':>13} {'traj':>9} {'limit':>9} | {'RMS: glob':>9} {'limit':>9} | "
          f"{'ok':>3} {'repr':>7} | {'traj/glob':>9} {'F [N]':>5} {'exact mdl':>9} "
          f"{'exact res':>9} | {'t [s]':>5}")
    for noise in args.noise:
        for seed in range(a, b + 1):
            t0 = time.perf_counter()
            m = run_study(seed=seed, noise=noise, out=None, progress=lambda s: None,
                          figures=False)
            r = _row(m)
            r["time_s"] = time.perf_counter() - t0
            rows.append(r)
            print(f"{seed:>4} {noise:>5.2f} | {r['local_peak_ez']:>13.3e} "
                  f"{r['global_peak_ez']:>9.3e} "
                  f"{r['trajectory_peak_ez']:>9.3e} {r['limit_peak_ez']:>8.1e} | "
                  f"{r['global_peak_wafer_rms']:>13.3e} {r['trajectory_peak_wafer_rms']:>9.3e} "
                  f"{r['limit_peak_wafer_rms']:>9.3e} | {r['global_rms_wafer']:>9.3e} "
                  f"{r['limit_rms_wafer']:>9.3e} | {'yes' if r['bounds_hold'] else 'NO':>3} "
                  f"{r['max_rel_reproduction_error']:>7.1e} | {r['traj_ratio']:>9.3f} "
                  f"{r['traj_peak_force']:>5.1f} {r['diag_exact_model_peak_ez']:>9.2e} "
                  f"{r['diag_exact_residual_peak_ez']:>9.2e} | {r['time_s']:>5.0f}", flush=True)
    solve = {c: max(r[f"solve_{c}_s"] for r in rows) for c in FIGS}
    print("longest limit solves [s]: " + ", ".join(f"{c} {t:.1f}" for c, t in solve.items()))
    print(f"bounds hold in {sum(r['bounds_hold'] for r in rows)} of {len(rows)} cases")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
