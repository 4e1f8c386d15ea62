"""Robustness of the wafer-stage study (issue 7, criterion 3).

Runs :func:`spatial_hinf.simulation.run_study` for several noise seeds and noise
levels and prints the global/local ratios beside the physical floor.

    python benchmarks/study.py [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

from spatial_hinf.simulation import run_study

CASES = [(0, 0.01), (1, 0.01), (2, 0.01), (0, 0.005), (0, 0.02)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the table as JSON")
    args = parser.parse_args()
    rows = []
    print(f"{'seed':>4} {'noise':>6} {'peak e_z ratio':>14} {'floor ratio':>11} "
          f"{'ach/floor':>9} {'wafer RMS ratio':>15} {'local peak g/l':>14} {'time [s]':>8}")
    for seed, noise in CASES:
        t0 = time.perf_counter()
        m = run_study(seed=seed, noise=noise, out=None, progress=lambda s: None)
        dt = time.perf_counter() - t0
        row = {"seed": seed, "noise": noise, "ratio_peak_ez": m["ratio_peak_ez"],
               "floor_ratio": m["quasi_static_ratio"], "ratio_rms_wafer": m["ratio_rms_wafer"],
               "local_peak_ratio": m["global"]["peak_local"] / m["local"]["peak_local"],
               "time_s": dt}
        rows.append(row)
        print(f"{seed:>4} {noise:>6.3f} {row['ratio_peak_ez']:>14.3f} {row['floor_ratio']:>11.3f} "
              f"{row['ratio_peak_ez'] / row['floor_ratio']:>9.2f} {row['ratio_rms_wafer']:>15.3f} "
              f"{row['local_peak_ratio']:>14.2f} {dt:>8.1f}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
