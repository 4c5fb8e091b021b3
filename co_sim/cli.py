"""The ``dmp-cosim`` command line: a thin shell over the Python API of ``co_sim``."""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_demo(args) -> int:
    from co_sim.demo import run_demo

    result = run_demo(args.out)
    print(json.dumps(result, indent=2))
    return 0


def _cmd_bench(args) -> int:
    from co_sim import bench

    if args.what == "dmp":
        r = bench.bench_dmp(steps=args.steps)
        print(f"coupled 3-D DMP online step (evaluate + step): {r['online_step_us']:8.2f} us   (target <= 20 us)")
        print(f"  of which step only:                          {r['step_only_us']:8.2f} us")
        print(f"learning a 1000-sample demo, 30 kernels, LS:   {r['learn_1000_samples_ms']:8.3f} ms")
        print(f"learning a 1000-sample demo, 30 kernels, LWR:  {r['learn_1000_samples_lwr_ms']:8.3f} ms")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dmp-cosim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="learn a demo, run the coupled DMP against a disturbance, plot")
    demo.add_argument("--out", default="results/demo", help="output folder (default: results/demo)")
    demo.set_defaults(func=_cmd_demo)

    bench = sub.add_parser("bench", help="print micro-benchmarks")
    bench.add_argument("what", choices=["dmp"], help="what to benchmark")
    bench.add_argument("--steps", type=int, default=20000, help="steps per timed repetition (default: 20000)")
    bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:
        print(f"dmp-cosim: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
