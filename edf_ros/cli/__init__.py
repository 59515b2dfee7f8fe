"""The ``edf`` command: ``edf <subcommand> [options]``.

Each subcommand is a module in this package with a ``main(argv) -> int``;
``SUBCOMMANDS`` maps names to those modules so the dispatcher imports only
the one that runs (start-up stays fast, and ``edf demos`` never imports torch
models).
"""

from __future__ import annotations

import importlib
import sys

# name -> (module, one-line help). Add a line here when a subcommand lands.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demos": ("edf_ros.cli.demos", "collect scripted demonstrations in simulation"),
    "sim": ("edf_ros.cli.sim", "look at simulated scenes (edf sim show ...)"),
    "record-demo": (
        "edf_ros.cli.record",
        "one demonstration record from your own robot's clouds and poses",
    ),
    "train": ("edf_ros.cli.train", "train a task's pick and place models from demonstrations"),
    "infer": ("edf_ros.cli.infer", "ranked pick/place poses for a saved cloud, offline"),
    "eval": ("edf_ros.cli.eval", "success rates of a trained task in simulation"),
    "publish-cloud": (
        "edf_ros.ros.publish_cloud",
        "publish a saved .npz/.ply cloud as PointCloud2",
    ),
    "bench": ("edf_ros.cli.bench", "speed, memory and scaling report (bench.json, bench.md)"),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in SUBCOMMANDS:
        width = max((len(n) for n in SUBCOMMANDS), default=0)
        lines = [f"  {name:<{width}}  {text}" for name, (_, text) in SUBCOMMANDS.items()]
        print("usage: edf <subcommand> [options]\n\nsubcommands:\n" + "\n".join(lines))
        if argv and argv[0] not in ("-h", "--help"):
            print(f"\nedf: unknown subcommand '{argv[0]}'", file=sys.stderr)
            return 2
        return 0
    module = importlib.import_module(SUBCOMMANDS[argv[0]][0])
    return int(module.main(argv[1:]) or 0)


if __name__ == "__main__":
    sys.exit(main())
