"""``edf bench``: measure speed, memory and scaling; writes bench.json and bench.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="edf bench", description=__doc__)
    parser.add_argument(
        "--quick", action="store_true", help="CI smoke run (under two minutes on 2 cores)"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/bench"), help="report folder")
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch threads (default: torch's; 1 with --quick, which must stay fast on a "
        "shared CI machine, where 2 threads on 2 busy cores ran 3-10x slower than 1)",
    )
    parser.add_argument("--task", default="mug", help="scene, demos and shipped models")
    parser.add_argument("--config", type=Path, default=None, help="default: config/bench.yaml")
    parser.add_argument("--no-ros", action="store_true", help="skip the infer_node process")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import torch

    from edf_ros.bench import load_bench_config, run_bench, write_report
    from edf_ros.config import ConfigError

    threads = args.threads or (1 if args.quick else None)
    if threads:
        torch.set_num_threads(threads)
    if args.device == "cuda" and not torch.cuda.is_available():
        print("edf bench: --device cuda, but torch sees no CUDA device", file=sys.stderr)
        return 2
    mode = "quick" if args.quick else "full"
    try:
        config = load_bench_config(mode, args.config)
        report = run_bench(config, mode, args.device, args.task, ros=not args.no_ros)
    except (OSError, ValueError, ConfigError) as error:
        print(f"edf bench: {error}", file=sys.stderr)
        return 1
    paths = write_report(report, args.out)
    print(f"edf bench ({mode}): {report['total_seconds']:.0f} s -> " + ", ".join(
        str(p) for p in paths.values()))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
