"""The ``spatial-hinf`` command line.

``spatial-hinf demo --out DIR [--json] [--seed N]`` runs the library's main job,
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
    m = run_study(seed=args.seed, noise=args.noise, out=args.out, json_metrics=args.json,
                  progress=_progress)
    g, lo = m["global"], m["local"]
    print(f"peak |e_z|: global {g['peak_ez']:.3e} m, local {lo['peak_ez']:.3e} m, "
          f"ratio {m['ratio_peak_ez']:.3f} (physical floor {m['floor_ratio']:.3f})")
    print(f"wafer RMS:  global {g['rms_wafer']:.3e} m, local {lo['rms_wafer']:.3e} m")
    print(f"local peak: global {g['peak_local']:.3e} m, local {lo['peak_local']:.3e} m")
    _progress(f"done in {m['wall_time_s']:.1f} s; results in {args.out}")
    return 0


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
    args = parser.parse_args(argv)
    if args.command == "demo":
        return _demo(args)
    parser.error(f"unknown command {args.command!r}")  # pragma: no cover
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
