"""``edf demos``: collect validated scripted demonstrations in simulation."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from edf_ros.cli.sim import add_sim_config_args, load_sim_config
from edf_ros.config import ConfigError


def main(argv: list[str] | None = None) -> int:
    from tqdm import tqdm

    from edf_ros.sim.config import SCENARIOS, TASKS
    from edf_ros.sim.demos import collect_demos
    from edf_ros.sim.tasks import DEMO_MODES

    parser = argparse.ArgumentParser(prog="edf demos", description=__doc__)
    parser.add_argument("--task", choices=TASKS, required=True)
    parser.add_argument("--n", type=int, default=10, help="demonstrations to collect")
    parser.add_argument(
        "--mode",
        choices=DEMO_MODES,
        default="rim",
        help="fixed: same rim spot; rim: anywhere on the rim; rim_or_handle: rim or handle",
    )
    parser.add_argument("--scenario", choices=SCENARIOS, default="upright")
    parser.add_argument("--seed", type=int, default=0, help="first scene seed")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    add_sim_config_args(parser)
    args = parser.parse_args(argv)
    if args.n < 1:
        parser.error("--n must be at least 1")
    try:
        config = load_sim_config(args)
    except ConfigError as error:
        parser.error(str(error))
    start = time.perf_counter()
    failures: list[str] = []
    with tqdm(total=args.n, desc=f"{args.task} demos", unit="demo") as bar:

        def on_attempt(ok: bool, reason: str) -> None:
            if ok:
                bar.update(1)
            else:
                failures.append(reason)
                bar.set_postfix(failed=len(failures))

        written = collect_demos(
            args.task,
            args.n,
            args.mode,
            args.out,
            config,
            args.scenario,
            args.seed,
            on_attempt=on_attempt,
        )
    elapsed = time.perf_counter() - start
    print(
        f"wrote {len(written)} demonstrations to {args.out} in {elapsed:.1f} s "
        f"({len(failures)} failed attempts discarded)"
    )
    for reason in sorted(set(failures)):
        print(f"  discarded: {reason}", file=sys.stderr)
    return 0 if len(written) == args.n else 1
