"""``edf eval``: success rates of a trained task in simulation, the paper's way.

``edf eval --task mug --checkpoint models/mug --scenario full --trials 100 --out DIR``
evaluates one cell. ``edf eval --table --out reports/`` evaluates every cell of
the paper's Tables II-IV whose models exist (``models/<task>``,
``models/<task>_type0``, ``models/mug_<mode>``), reusing reports already in
``--out``, and writes ``tables.md`` with the paper's figures beside ours.

For diagnosis (not the paper's protocol): ``--pick expert`` lets the scripted
demonstrator pick, so the place rate measures the place model alone; ``--diagnose``
scores every feasible demonstrator pose with the model in each stage the model ran and
counts failures lost by the sampler (one scored lower than the executed pose) and by
the model (none did).
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from tqdm import tqdm

from edf_ros.evaluation import run_trials, write_report
from edf_ros.evaluation.tables import DEMO_MODES, SCENARIOS, TASKS, report_name, write_tables
from edf_ros.paths import models_dir
from edf_ros.policy import PolicyError


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="edf eval", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", choices=TASKS)
    parser.add_argument("--checkpoint", type=Path, help="folder with pick.pt, place.pt")
    parser.add_argument("--scenario", default="full", choices=SCENARIOS)
    parser.add_argument("--table", action="store_true", help="all cells of Tables II-IV")
    parser.add_argument("--models", type=Path, default=None, help="--table: default models/")
    parser.add_argument("--rerun", action="store_true", help="--table: redo existing reports")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=100_000, help="held out from demo seeds")
    parser.add_argument("--workers", type=int, default=2, help="trial processes (cores)")
    parser.add_argument("--sampler", default="default", help="section of config/sampling.yaml")
    parser.add_argument("--images", type=int, default=4, help="trials to save a picture of")
    parser.add_argument(
        "--pick",
        default="model",
        choices=("model", "expert"),
        help="who picks: the policy, or the scripted demonstrator (isolates the place model)",
    )
    parser.add_argument(
        "--diagnose",
        action="store_true",
        help="also score the demonstrator's poses per stage: sampler or model lost a failure",
    )
    parser.add_argument(
        "--replans",
        type=int,
        default=2,
        help="times a stage samples again with a new seed while the planner accepts none "
        "of its poses (0: execute the best-ranked at once)",
    )
    parser.add_argument("--out", required=True, type=Path, help="report folder")
    args = parser.parse_args(argv)
    if not args.table and (args.task is None or args.checkpoint is None):
        parser.error("--task and --checkpoint are required (or use --table)")
    if args.trials < 1:
        parser.error("--trials must be >= 1")
    if args.replans < 0:
        parser.error("--replans must be >= 0")
    if args.table and args.pick != "model":
        parser.error("--table evaluates the paper's protocol: the policy picks (no --pick)")
    return args


def evaluate(args, task: str, checkpoint: Path, scenario: str, out: Path) -> dict:
    """One cell: ``args.trials`` seeded trials into ``out``; returns the summary."""
    seeds = list(range(args.first_seed, args.first_seed + args.trials))
    out.mkdir(parents=True, exist_ok=True)
    header = {
        "task": task,
        "scenario": scenario,
        "checkpoint": str(checkpoint),
        "sampler": args.sampler,
        "pick": args.pick,
        "replans": args.replans,
        "seeds": seeds,
        "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    start = time.perf_counter()
    trials = run_trials(
        checkpoint,
        task,
        scenario,
        seeds,
        args.workers,
        args.sampler,
        image_dir=str(out),
        num_images=args.images,
        expert_pick=args.pick == "expert",
        diagnose=args.diagnose,
        replans=args.replans,
    )
    results = []
    bar = tqdm(trials, total=len(seeds), desc=f"eval {task}/{scenario}", unit="trial")
    for result in bar:
        results.append(result)
        bar.set_postfix(success=f"{sum(r.success for r in results)}/{len(results)}")
    header["wall_time_s"] = time.perf_counter() - start
    summary = write_report(out, header, results)
    total = summary["total"]
    print(
        f"{task}/{scenario} ({checkpoint}): total success {total['rate']:.2f} "
        f"(95% CI {total['ci95'][0]:.2f}-{total['ci95'][1]:.2f}), report in {out}"
    )
    return summary


def table_cells(models: Path):
    """(task, scenario, variant, mode, checkpoint) of every cell of Tables II-IV."""
    for task in TASKS:
        for scenario in SCENARIOS:
            yield task, scenario, "edf", "rim", models / task
        yield task, "full", "type0", "rim", models / f"{task}_type0"
    for mode in DEMO_MODES:
        if mode != "rim":
            yield "mug", "full", "edf", mode, models / f"mug_{mode}"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if not args.table:
            evaluate(args, args.task, args.checkpoint, args.scenario, args.out)
            return 0
        models = args.models or models_dir()
        for task, scenario, variant, mode, checkpoint in table_cells(models):
            out = args.out / report_name(task, scenario, variant, mode)
            if not (checkpoint / "pick.pt").exists():
                print(f"skip {out.name}: no models in {checkpoint}")
            elif args.rerun or not (out / "report.json").exists():
                evaluate(args, task, checkpoint, scenario, out)
        print(write_tables(args.out))
    except PolicyError as error:
        print(f"edf eval: {error}", file=sys.stderr)
        return 1
    return 0
