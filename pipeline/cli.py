"""Command line: ``python -m pipeline bench env`` and the pilot's success check."""

from __future__ import annotations

import argparse
import sys

from pipeline.lexicon import InstructionError


def _bench(args: argparse.Namespace) -> int:
    from pipeline.bench import bench_agents, bench_encoders, bench_env

    if args.what == "env":
        print(bench_env(steps=args.steps, rounds=args.rounds, seed=args.seed))
    elif args.what == "encoders":
        print(bench_encoders(seed=args.seed))
    else:
        print(bench_agents(steps=args.steps))
    return 0


def _pilot(args: argparse.Namespace) -> int:
    from pipeline.pilot import pilot_success_table

    print(pilot_success_table(seeds=args.seeds, noise=args.noise, first_seed=args.first_seed))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    bench = commands.add_parser("bench", help="measure steps/s side by side (see pipeline/bench.py)")
    bench.add_argument(
        "what",
        choices=["env", "encoders", "agents"],
        help="env: plain vs guided env, frames vs Gymnasium's render; encoders: CNN and GRU latency; "
        "agents: guided observations and SAC training vs the plain lander",
    )
    bench.add_argument("--steps", type=int, default=3000, help="steps per round (default 3000)")
    bench.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    bench.add_argument("--seed", type=int, default=0)
    bench.set_defaults(run=_bench)

    pilot = commands.add_parser("pilot", help="fly the scripted pilot on the training and evaluation paths")
    pilot.add_argument("--seeds", type=int, default=10, help="episodes per path (default 10)")
    pilot.add_argument("--first-seed", type=int, default=0)
    pilot.add_argument("--noise", type=float, default=0.0, help="action noise std (default 0)")
    pilot.set_defaults(run=_pilot)

    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except InstructionError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
