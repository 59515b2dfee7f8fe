"""``make demo``: the three nodes on loopback DDS run full pick-and-place episodes.

Starts mock_robot_node, perception_node and infer_node (continuous mode) as
processes, watches the topics as a task planner would, prints each step with
its time, resets the robot between episodes, and stops every process cleanly
(also on Ctrl-C). Run ``python -m edf_ros.ros.demo --help`` for the options.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from edf_ros.paths import config_path, models_dir


def node_command(module: str, parameters: list[str]) -> list[str]:
    """argv that runs node ``module`` with its config/<node>.yaml and ``-p`` overrides."""
    name = module.rsplit(".", 1)[-1]
    args = [sys.executable, "-m", module, "--ros-args"]
    args += ["--params-file", str(config_path(f"{name}.yaml"))]
    for parameter in parameters:
        args += ["-p", parameter]
    return args


def node_process(module: str, parameters: list[str], log_dir: Path, env) -> subprocess.Popen:
    log = open(log_dir / f"{module.rsplit('.', 1)[-1]}.log", "w")  # noqa: SIM115 (lives with the process)
    command = node_command(module, parameters)
    return subprocess.Popen(
        command, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env
    )


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="make demo", description=__doc__)
    parser.add_argument("--task", default="mug", choices=("mug", "bowl", "bottle"))
    parser.add_argument("--scenario", default="full")
    parser.add_argument(
        "--seed", type=int, default=100_000, help="first episode (held out from demos)"
    )
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--checkpoint", type=Path, default=None, help="default: models/<task>")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per episode")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    checkpoint = args.checkpoint or models_dir() / args.task
    if not (checkpoint / "pick.pt").exists() or not (checkpoint / "place.pt").exists():
        print(
            f"demo: no trained models in {checkpoint} (pick.pt, place.pt); see README 'Training'"
        )
        return 1
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never multicast off the machine
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    args.out.mkdir(parents=True, exist_ok=True)
    images = args.out / "images"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    start = time.monotonic()
    print(
        f"demo: {args.task}/{args.scenario}, {args.episodes} episode(s), models {checkpoint}, "
        f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} on loopback; logs in {args.out}"
    )
    processes = [
        node_process("edf_ros.ros.perception_node", ["input_qos:=latched"], args.out, env),
        node_process(
            "edf_ros.ros.infer_node",
            [f"checkpoint_dir:={checkpoint}", "continuous:=true", f"task:={args.task}"],
            args.out,
            env,
        ),
        node_process(
            "edf_ros.ros.mock_robot_node",
            [
                f"task:={args.task}",
                f"scenario:={args.scenario}",
                f"seed:={args.seed}",
                f"image_dir:={images}",
                "input:=candidates",  # the robot executes the best feasible candidate
            ],
            args.out,
            env,
        ),
    ]
    try:
        from edf_ros.ros.demo_monitor import run_episodes

        successes = run_episodes(args.episodes, args.timeout, start, processes)
    except KeyboardInterrupt:
        print("\ndemo: interrupted")
        successes = None
    finally:
        for process in processes:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        codes = []
        for process in processes:
            try:
                codes.append(process.wait(timeout=20))
            except subprocess.TimeoutExpired:
                process.kill()
                codes.append(process.wait())
        print(f"demo: nodes stopped (exit codes {codes})")
    if successes is None:
        return 130
    rate = sum(successes) / len(successes) if successes else 0.0
    print(
        f"demo: {sum(successes)}/{len(successes)} episodes succeeded ({rate:.2f}); "
        f"pictures in {images}; total {time.monotonic() - start:.1f} s"
    )
    # The demo itself worked when every episode reached its robot's verdict; a failed
    # pick or place is the model's result, reported above, not a broken pipeline.
    return 0 if len(successes) == args.episodes and None not in successes else 3


if __name__ == "__main__":
    sys.exit(main())
