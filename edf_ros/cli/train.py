"""``edf train``: train the pick and place models of a task from demonstration records."""

from __future__ import annotations

import argparse
import functools
import shlex
import sys
import time
from pathlib import Path

import torch

from edf_ros.config import ConfigError, load_config, save_config
from edf_ros.model import EDFModel, load_model_config
from edf_ros.paths import config_path
from edf_ros.policy import STAGES, load_sampler_config
from edf_ros.training import StageExample, TrainConfig, train_best_of, train_stage


def stage_examples(records, stage: str) -> list[StageExample]:
    """The pick or place half of each demonstration record."""
    if stage == "pick":
        return [StageExample(r.scene_pick, r.pick_pose) for r in records]
    return [StageExample(r.scene_place, r.place_pose, r.grasp) for r in records]


def load_records(demo_dir: Path, task: str):
    from edf_ros.demonstrations import RecordError, load_record

    paths = sorted(demo_dir.glob("*.npz"))
    if not paths:
        raise FileNotFoundError(f"no demonstration records (*.npz) in {demo_dir}")
    records = [load_record(p) for p in paths]
    wrong = [p.name for p, r in zip(paths, records, strict=True) if r.task != task]
    if wrong:
        raise RecordError(f"records of another task than {task!r}: {wrong}")
    return records


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="edf train", description=__doc__)
    parser.add_argument(
        "--task", required=True, help="task name recorded in the demos (mug, bowl, bottle)"
    )
    parser.add_argument(
        "--demos", required=True, type=Path, help="folder of demonstration records"
    )
    parser.add_argument(
        "--out", required=True, type=Path, help="checkpoint folder (resumes if present)"
    )
    parser.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES)
    parser.add_argument(
        "--model-config", type=Path, default=None, help="default: config/model.yaml"
    )
    parser.add_argument(
        "--train-config", type=Path, default=None, help="default: config/train.yaml"
    )
    parser.add_argument(
        "--model-section",
        action="append",
        default=[],
        metavar="STAGE=SECTION",
        help="model config section for a stage (default: the stage's name), e.g. "
        "place=place_colour",
    )
    parser.add_argument(
        "--train-section",
        action="append",
        default=[],
        metavar="STAGE=SECTION",
        help="training config section for a stage (default: the stage's name), e.g. "
        "place=place_plate",
    )
    parser.add_argument(
        "--iterations", type=int, default=None, help="override the config's iterations"
    )
    parser.add_argument(
        "--threads", type=int, default=None, help="torch threads (default: torch's)"
    )
    parser.add_argument("--no-progress", action="store_true")
    return parser.parse_args(argv)


def _stage_sections(items: list[str], flag: str) -> dict[str, str]:
    """``["place=place_colour"]`` to ``{"place": "place_colour"}``, checked."""
    sections = dict(item.split("=", 1) for item in items if "=" in item)
    if len(sections) != len(items) or set(sections) - set(STAGES):
        raise ValueError(f"{flag} takes STAGE=SECTION with a stage in {STAGES}")
    return sections


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    model_yaml = args.model_config or config_path("model.yaml")
    train_yaml = args.train_config or config_path("train.yaml")
    try:
        sections = _stage_sections(args.model_section, "--model-section")
        train_sections = _stage_sections(args.train_section, "--train-section")
        records = load_records(args.demos, args.task)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "command.txt").write_text(
            "edf train " + shlex.join(sys.argv[2:] if argv is None else argv) + "\n"
        )
        for stage in args.stages:
            model_config = load_model_config(model_yaml, sections.get(stage, stage))
            train_config = load_config(TrainConfig, train_yaml, train_sections.get(stage, stage))
            if args.iterations:
                train_config = TrainConfig(
                    **{**train_config.__dict__, "iterations": args.iterations}
                )
            save_config(model_config, args.out / f"{stage}_model.yaml")
            sampler = (
                load_sampler_config(train_config.mcmc_sampler)
                if train_config.estimator == "mcmc"
                else None
            )
            start = time.perf_counter()
            examples = stage_examples(records, stage)
            if train_config.restarts.count > 1:
                log, summary = train_best_of(
                    functools.partial(EDFModel, model_config),
                    examples,
                    train_config,
                    args.out,
                    stage,
                    functools.partial(train_stage, mcmc_sampler=sampler),
                    progress=not args.no_progress,
                )
                for run in summary["runs"]:
                    print(
                        f"{stage}: seed {run['seed']}: its best sampled poses meet the scene "
                        f"{run['median_cm']:.2f} cm from where the demonstrations do (median)"
                        + (" <- kept" if run["seed"] == summary["chosen_seed"] else "")
                    )
            else:
                torch.manual_seed(train_config.seed)
                log = train_stage(
                    EDFModel(model_config),
                    examples,
                    train_config,
                    args.out,
                    stage,
                    sampler,
                    progress=not args.no_progress,
                )
            print(
                f"{stage}: {len(log)} iterations, final loss {log[-1]['loss']:.3f}, "
                f"demo rank {log[-1]['demo_rank']:.3f}, {time.perf_counter() - start:.0f} s "
                f"-> {args.out / (stage + '.pt')}"
            )
    except (OSError, ValueError, ConfigError) as error:
        print(f"edf train: {error}", file=sys.stderr)
        return 1
    return 0
