"""Expert sweeps: the scripted expert's success per task and scenario over many seeds.

A sweep runs :func:`edf_ros.sim.demos.run_expert` (without rendering) on
every ``(task, scenario, seed)`` and reports, per cell, the successes, the
rate and the failures grouped by reason (numbers in a reason are replaced by
``#`` so that, say, every "object rose only # m" lands in one group; the raw
reason of each failed seed is kept too). It is how we know the world is
solvable and a correct placement holds: the learned policy is measured
against targets near 0.97, so the expert should be well above that.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor

from edf_ros.sim.config import SimConfig
from edf_ros.sim.demos import run_expert

__all__ = ["format_table", "parse_seeds", "sweep"]

_NUMBER = re.compile(r"-?\d+(\.\d+)?")


def parse_seeds(text: str) -> list[int]:
    """``"0:100"`` (half-open range), ``"3,7,9"`` or ``"5"`` to a list of seeds."""
    try:
        if ":" in text:
            start, _, stop = text.partition(":")
            seeds = list(range(int(start), int(stop)))
        else:
            seeds = [int(part) for part in text.split(",") if part.strip()]
    except ValueError as error:
        raise ValueError(f"seeds must look like 0:100 or 3,7,9, got {text!r}") from error
    if not seeds:
        raise ValueError(f"no seeds in {text!r}")
    return seeds


def _run(job: tuple[str, str, int, str, SimConfig]) -> tuple[str, str, int, str]:
    task, scenario, seed, mode, config = job
    record, reason = run_expert(task, scenario, seed, mode, config, observe=False)
    return task, scenario, seed, "" if record is not None else reason


def sweep(
    tasks: Sequence[str],
    scenarios: Sequence[str],
    seeds: Iterable[int],
    config: SimConfig,
    mode: str = "rim",
    workers: int = 1,
    on_result: Callable[[str, str, int, str], None] | None = None,
) -> dict:
    """Run the expert on every cell and seed; a JSON-ready report.

    Args:
        on_result: called with ``(task, scenario, seed, reason)`` after each
            episode (``reason`` empty on success), e.g. to advance a progress bar.

    Returns:
        ``{"mode", "seeds", "cells": [{"task", "scenario", "n", "successes",
        "rate", "failures": {reason: count}, "failed_seeds": {seed: reason}}]}``.
    """
    seeds = list(seeds)
    jobs = [(t, s, seed, mode, config) for t in tasks for s in scenarios for seed in seeds]
    outcomes: dict[tuple[str, str], dict[int, str]] = {}
    for task in tasks:
        for scenario in scenarios:
            outcomes[(task, scenario)] = {}

    def record(result: tuple[str, str, int, str]) -> None:
        task, scenario, seed, reason = result
        outcomes[(task, scenario)][seed] = reason
        if on_result is not None:
            on_result(task, scenario, seed, reason)

    if workers <= 1:
        for job in jobs:
            record(_run(job))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for result in pool.map(_run, jobs, chunksize=1):
                record(result)
    cells = []
    for (task, scenario), by_seed in outcomes.items():
        failed = {seed: reason for seed, reason in sorted(by_seed.items()) if reason}
        groups: dict[str, int] = {}
        for reason in failed.values():
            key = _NUMBER.sub("#", reason)
            groups[key] = groups.get(key, 0) + 1
        n = len(by_seed)
        cells.append(
            {
                "task": task,
                "scenario": scenario,
                "n": n,
                "successes": n - len(failed),
                "rate": (n - len(failed)) / n if n else 0.0,
                "failures": dict(sorted(groups.items(), key=lambda kv: -kv[1])),
                "failed_seeds": {str(seed): reason for seed, reason in failed.items()},
            }
        )
    return {"mode": mode, "seeds": [min(seeds), max(seeds) + 1, len(seeds)], "cells": cells}


def format_table(report: dict) -> str:
    """A plain-text table: one row per task, one column per scenario, ``successes/n``."""
    cells = report["cells"]
    tasks = list(dict.fromkeys(c["task"] for c in cells))
    scenarios = list(dict.fromkeys(c["scenario"] for c in cells))
    by = {(c["task"], c["scenario"]): c for c in cells}
    width = max(11, *(len(s) + 2 for s in scenarios))
    lines = ["task".ljust(8) + "".join(s.rjust(width) for s in scenarios)]
    for task in tasks:
        row = task.ljust(8)
        for scenario in scenarios:
            c = by[(task, scenario)]
            row += f"{c['successes']}/{c['n']}".rjust(width)
        lines.append(row)
    for c in cells:
        for reason, count in c["failures"].items():
            lines.append(f"  {c['task']}/{c['scenario']}: {count} x {reason}")
    return "\n".join(lines)
