"""The ``spatial-hinf`` command line.

``spatial-hinf demo --out DIR [--json] [--seed N] [--actuators 4|6|8]`` runs the library's main job,
the wafer-stage study of paper Sec. 5.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["main"]


def _progress(msg: str) -> None:
    print(f"[spatial-hinf] {msg}", flush=True)


def _demo(args: argparse.Namespace) -> int:
    from .simulation import run_study
    from .wafer_stage import WaferStage

    print(f"{'mode':>4}  {'kind':<8}  {'freq [Hz]':>10}  {'zeta [%]':>8}")
    for row in WaferStage().mode_table():
        print(f"{row['mode']:>4}  {row['kind']:<8}  {row['freq_hz']:>10.1f}  "
              f"{100 * row['zeta']:>8.2f}")
    compare = (4, 6, 8) if args.actuators != 4 else ()
    m = run_study(seed=args.seed, noise=args.noise, out=args.out, json_metrics=args.json,
                  progress=_progress, actuators=args.actuators, compare_actuators=compare)
    g, lo = m["global"], m["local"]
    print(f"peak |e_z|: global {g['peak_ez']:.3e} m, local {lo['peak_ez']:.3e} m, "
          f"ratio {m['ratio_peak_ez']:.3f} (quasi-static reference {m['quasi_static_ratio']:.3f})")
    print(f"wafer RMS:  global {g['rms_wafer']:.3e} m, local {lo['rms_wafer']:.3e} m")
    print(f"local peak: global {g['peak_local']:.3e} m, local {lo['peak_local']:.3e} m")
    _print_limits(m)
    _progress(f"done in {m['wall_time_s']:.1f} s; results in {args.out}")
    return 0


def _print_limits(m: dict) -> None:
    """The trajectory-aware design, the limits and the over-actuation table."""
    t = m["trajectory"]
    print(f"trajectory-aware: peak |e_z| {t['peak_ez']:.3e} m "
          f"({m['ratio_trajectory_global_peak_ez']:.3f} x global), wafer RMS "
          f"{t['rms_wafer']:.3e} m, peak force {t['peak_force']:.1f} N")
    print(f"limits (any forces): peak |e_z| {m['limit_peak_ez']:.2e} m, peak wafer RMS "
          f"{m['limit_peak_wafer_rms']:.3e} m, time-RMS wafer {m['limit_rms_wafer']:.3e} m")
    if "overactuation" in m:
        print(f"{'actuators':>9}  {'peak e_z glob':>13}  {'traj':>9}  {'limit':>9}  "
              f"{'pk wafer RMS glob':>17}  {'traj':>9}  {'limit':>9}")
        for n_a, o in m["overactuation"].items():
            print(f"{n_a:>9}  {o['global']['peak_ez']:>13.3e}  {o['trajectory']['peak_ez']:>9.3e}  "
                  f"{o['limit_peak_ez']:>9.2e}  {o['global']['peak_wafer_rms']:>17.3e}  "
                  f"{o['trajectory']['peak_wafer_rms']:>9.3e}  {o['limit_peak_wafer_rms']:>9.3e}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``spatial-hinf`` console script.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Process exit code.
    """
    parser = argparse.ArgumentParser(prog="spatial-hinf", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the wafer-stage study (paper Sec. 5)")
    demo.add_argument("--out", default="demo_out", help="output directory (default: demo_out)")
    demo.add_argument("--json", action="store_true", help="write metrics.json")
    demo.add_argument("--seed", type=int, default=0, help="noise seed (default: 0)")
    demo.add_argument("--noise", type=float, default=0.01,
                      help="relative FRF noise level (default: 0.01)")
    demo.add_argument("--actuators", type=int, choices=(4, 6, 8), default=4,
                      help="control actuators (default: 4, the paper's); 6 or 8 adds the "
                           "4/6/8 over-actuation table and figure")
    args = parser.parse_args(argv)
    if args.command == "demo":
        return _demo(args)
    parser.error(f"unknown command {args.command!r}")  # pragma: no cover
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
