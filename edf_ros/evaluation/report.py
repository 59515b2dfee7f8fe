"""Evaluation reports: success rates with 95% intervals, times, failures; JSON and markdown."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from edf_ros.evaluation.runner import TrialResult
from edf_ros.evaluation.stats import wilson_interval

__all__ = ["summarize", "write_report"]


def _rate(successes: int, trials: int) -> dict:
    low, high = wilson_interval(successes, trials)
    return {
        "successes": successes,
        "trials": trials,
        "rate": successes / trials if trials else 0.0,
        "ci95": [low, high],
    }


def _median(values) -> float | None:
    finite = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(finite)) if finite else None


def summarize(results: list[TrialResult]) -> dict:
    """Pick, place (given a successful pick) and total success, median times, failure reasons."""
    picks = sum(r.pick_success for r in results)
    reasons = Counter(
        r.pick_reason if not r.pick_success else r.place_reason for r in results if not r.success
    )
    return {
        "pick": _rate(picks, len(results)),
        "place": _rate(sum(r.place_success for r in results), picks),
        "total": _rate(sum(r.success for r in results), len(results)),
        "median_pick_time_s": _median([r.pick_time_s for r in results]),
        "median_place_time_s": _median([r.place_time_s for r in results]),
        "failure_reasons": dict(reasons.most_common()),
    }


def _cell(rate: dict) -> str:
    low, high = rate["ci95"]
    return f"{rate['rate']:.2f} [{low:.2f}, {high:.2f}] ({rate['successes']}/{rate['trials']})"


def write_report(out_dir: Path, header: dict, results: list[TrialResult]) -> dict:
    """Write ``report.json`` and ``report.md`` into ``out_dir``; return the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarize(results)
    document = {**header, "summary": summary, "trials": [r.to_dict() for r in results]}
    (out_dir / "report.json").write_text(json.dumps(document, indent=2))
    times = [summary["median_pick_time_s"], summary["median_place_time_s"]]
    time_text = " / ".join("n/a" if t is None else f"{t:.2f} s" for t in times)
    lines = [
        f"# {header['task']} — scenario `{header['scenario']}`",
        "",
        f"Checkpoint `{header['checkpoint']}`, sampler `{header['sampler']}`, "
        f"{len(results)} trials, seeds {header['seeds'][0]}..{header['seeds'][-1]}.",
        "",
        "| stage | success [95% CI] |",
        "|---|---|",
        f"| pick | {_cell(summary['pick'])} |",
        f"| place (given pick) | {_cell(summary['place'])} |",
        f"| **total** | **{_cell(summary['total'])}** |",
        "",
        f"Median inference time, pick / place: {time_text}.",
        "",
        "| failure reason | trials |",
        "|---|---|",
        *[f"| {reason} | {count} |" for reason, count in summary["failure_reasons"].items()],
        "",
        *[f"![trial]({p.name})" for p in sorted(out_dir.glob("trial_*.png"))],
    ]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")
    return summary
