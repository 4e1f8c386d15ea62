"""The ``spatial-hinf`` command line.

``spatial-hinf demo --out DIR [--json] [--seed N]`` runs the library's main job,
the wafer-stage study of paper Sec. 5.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main"]


def _progress(msg: str) -> None:
    print(f"[spatial-hinf] {msg}", flush=True)


def _demo(args: argparse.Namespace) -> int:
    from .wafer_stage import WaferStage

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _progress("building the wafer-stage benchmark (free-free plate, Rayleigh-Ritz)")
    ws = WaferStage()
    print(f"{'mode':>4}  {'kind':<8}  {'freq [Hz]':>10}  {'zeta [%]':>8}")
    for row in ws.mode_table():
        print(f"{row['mode']:>4}  {row['kind']:<8}  {row['freq_hz']:>10.1f}  "
              f"{100 * row['zeta']:>8.2f}")
    _progress(f"simulating the FRF measurement (noise {args.noise:g}, seed {args.seed})")
    frf = ws.measure_frf(noise=args.noise, seed=args.seed)
    frf.save(out / "frf.npz")
    from .plotting import plot_frf

    fig = plot_frf(frf, [(0, 0), (1, 0), (10, 2), (20, 5)],
                   title="Measured FRF of the identification layout")
    fig.savefig(out / "frf.png", dpi=120)
    _progress(f"wrote {out / 'frf.png'} and {out / 'frf.npz'}")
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
