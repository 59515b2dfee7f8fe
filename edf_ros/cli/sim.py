"""``edf sim show`` renders a scene (camera views and point clouds) to an image file;
``edf sim sweep`` measures the scripted expert's success per task and scenario."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from edf_ros.config import ConfigError, load_config

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "sim.yaml"


def add_sim_config_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="sim YAML file")
    parser.add_argument(
        "--profile", default="default", help="section of the YAML file (default, ci, paper)"
    )


def load_sim_config(args: argparse.Namespace):
    from edf_ros.sim.config import SimConfig

    return load_config(SimConfig, args.config, section=args.profile)


def _scatter(ax, cloud, title: str, max_points: int = 6000) -> None:
    rng = np.random.default_rng(0)
    index = rng.permutation(len(cloud))[:max_points]
    xyz, rgb = cloud.xyz[index], cloud.rgb[index]
    ax.scatter(xyz[:, 0], xyz[:, 1], xyz[:, 2], c=rgb, s=1.5, depthshade=False)
    span = (xyz.max(0) - xyz.min(0)).max() / 2 if len(xyz) else 0.1
    centre = (xyz.max(0) + xyz.min(0)) / 2 if len(xyz) else np.zeros(3)
    for axis, c in zip("xyz", centre, strict=True):
        getattr(ax, f"set_{axis}lim")(c - span, c + span)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def show(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from edf_ros.sim import Episode

    config = load_sim_config(args)
    with Episode(args.task, args.scenario, args.seed, config) as episode:
        scene, images = episode.render_scene()
        grasp = None
        if not args.no_expert:
            T = episode.expert_pick_pose(args.mode)
            result = episode.execute_pick(T) if T is not None else None
            if result:
                grasp = episode.observe_grasp()
            print(f"expert pick: {result if result is not None else 'no feasible grasp'}")
    n = len(images)
    fig = plt.figure(figsize=(4 * max(n, 2), 8))
    for i, image in enumerate(images):
        ax = fig.add_subplot(2, max(n, 2), i + 1)
        ax.imshow(image)
        ax.set_axis_off()
        ax.set_title(f"camera {i}", fontsize=9)
    _scatter(
        fig.add_subplot(2, max(n, 2), max(n, 2) + 1, projection="3d"),
        scene,
        f"scene cloud (world), {len(scene)} points",
    )
    if grasp is not None:
        _scatter(
            fig.add_subplot(2, max(n, 2), max(n, 2) + 2, projection="3d"),
            grasp,
            f"grasp cloud (gripper frame), {len(grasp)} points",
        )
    fig.suptitle(f"{args.task} / {args.scenario} / seed {args.seed}")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    return 0


def _seeds(text: str) -> list[int]:
    from edf_ros.sim.sweep import parse_seeds

    try:
        return parse_seeds(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from error


def run_sweep(args: argparse.Namespace) -> int:
    import json

    from tqdm import tqdm

    from edf_ros.sim.sweep import format_table, sweep

    config = load_sim_config(args)
    seeds = args.seeds
    tasks, scenarios = args.task or ["mug", "bowl", "bottle"], args.scenario or None
    if scenarios is None:
        from edf_ros.sim.config import SCENARIOS

        scenarios = list(SCENARIOS)
    total = len(tasks) * len(scenarios) * len(seeds)
    failed = 0
    with tqdm(total=total, desc="expert sweep", unit="episode") as bar:

        def on_result(task: str, scenario: str, seed: int, reason: str) -> None:
            nonlocal failed
            failed += bool(reason)
            bar.set_postfix_str(f"{task}/{scenario} failed={failed}", refresh=False)
            bar.update(1)

        report = sweep(tasks, scenarios, seeds, config, args.mode, args.workers, on_result)
    report["profile"] = args.profile
    print(format_table(report))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=1) + "\n")
        print(f"wrote {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from edf_ros.sim.config import SCENARIOS, TASKS
    from edf_ros.sim.tasks import DEMO_MODES

    parser = argparse.ArgumentParser(prog="edf sim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("show", help="render a scene and its clouds to a PNG")
    p.add_argument("--task", choices=TASKS, default="mug")
    p.add_argument("--scenario", choices=SCENARIOS, default="upright")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mode", choices=DEMO_MODES, default="rim", help="expert grasp mode")
    p.add_argument(
        "--no-expert", action="store_true", help="skip the expert pick (no grasp cloud)"
    )
    p.add_argument("--out", type=Path, default=Path("scene.png"))
    add_sim_config_args(p)
    p.set_defaults(func=show)
    p = sub.add_parser(
        "sweep", help="the scripted expert's success per task and scenario over many seeds"
    )
    p.add_argument("--task", choices=TASKS, action="append", help="repeatable; default all")
    p.add_argument(
        "--scenario", choices=SCENARIOS, action="append", help="repeatable; default all"
    )
    p.add_argument(
        "--seeds", type=_seeds, default="0:100", help="half-open range 0:100 or a list 3,7,9"
    )
    p.add_argument("--mode", choices=DEMO_MODES, default="rim", help="expert grasp mode")
    p.add_argument("--workers", type=int, default=1, help="worker processes")
    p.add_argument("--out", type=Path, default=None, help="JSON report file")
    add_sim_config_args(p)
    p.set_defaults(func=run_sweep)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as error:
        parser.error(str(error))
    return 2
