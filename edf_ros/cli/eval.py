"""``edf eval``: success rates of a trained task in simulation, the paper's way."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tqdm import tqdm

from edf_ros.evaluation import run_trials, write_report
from edf_ros.policy import PolicyError

SCENARIOS = ("upright", "pose", "instance", "distractor", "full")


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="edf eval", description=__doc__)
    parser.add_argument("--task", required=True, choices=("mug", "bowl", "bottle"))
    parser.add_argument(
        "--checkpoint", required=True, type=Path, help="folder with pick.pt, place.pt"
    )
    parser.add_argument("--scenario", default="full", choices=SCENARIOS)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=100_000, help="held out from demo seeds")
    parser.add_argument("--workers", type=int, default=2, help="trial processes (cores)")
    parser.add_argument("--sampler", default="default", help="section of config/sampling.yaml")
    parser.add_argument("--images", type=int, default=4, help="trials to save a picture of")
    parser.add_argument("--out", required=True, type=Path, help="report folder")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.trials < 1:
        print("edf eval: --trials must be >= 1", file=sys.stderr)
        return 2
    seeds = list(range(args.first_seed, args.first_seed + args.trials))
    args.out.mkdir(parents=True, exist_ok=True)
    header = {
        "task": args.task,
        "scenario": args.scenario,
        "checkpoint": str(args.checkpoint),
        "sampler": args.sampler,
        "seeds": seeds,
    }
    start = time.perf_counter()
    results = []
    try:
        trials = run_trials(
            args.checkpoint,
            args.task,
            args.scenario,
            seeds,
            args.workers,
            args.sampler,
            image_dir=str(args.out),
            num_images=args.images,
        )
        bar = tqdm(
            trials, total=len(seeds), desc=f"eval {args.task}/{args.scenario}", unit="trial"
        )
        for result in bar:
            results.append(result)
            bar.set_postfix(success=f"{sum(r.success for r in results)}/{len(results)}")
    except PolicyError as error:
        print(f"edf eval: {error}", file=sys.stderr)
        return 1
    header["wall_time_s"] = time.perf_counter() - start
    summary = write_report(args.out, header, results)
    total = summary["total"]
    print(
        f"{args.task}/{args.scenario}: total success {total['rate']:.2f} "
        f"(95% CI {total['ci95'][0]:.2f}-{total['ci95'][1]:.2f}), report in {args.out}"
    )
    return 0
