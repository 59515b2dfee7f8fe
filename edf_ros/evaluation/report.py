"""Evaluation reports: success rates with 95% intervals, times, failures; JSON and markdown."""

from __future__ import annotations

import bisect
import json
import re
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from edf_ros.evaluation.runner import TrialResult
from edf_ros.evaluation.stats import wilson_interval

__all__ = ["group_reasons", "summarize", "write_report"]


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


_NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?")  # a measured value, not a name's digit


def group_reasons(reasons: dict[str, int]) -> list[tuple[str, int]]:
    """Failure reasons of one kind (the same text but for its measured numbers) merged
    into one row, each number shown as the range it took: ``tilted 80 to 99 deg``.
    Most frequent first."""
    groups: dict[str, list[tuple[list[str], int]]] = defaultdict(list)
    for reason, count in reasons.items():
        numbers = [n.removeprefix("-") if float(n) == 0 else n for n in _NUMBER.findall(reason)]
        groups[_NUMBER.sub("#", reason)].append((numbers, count))
    rows = []
    for kind, members in groups.items():
        text = kind
        for slot in range(kind.count("#")):
            values = sorted({numbers[slot] for numbers, _ in members}, key=float)
            span = values[0] if len(values) == 1 else f"{values[0]} to {values[-1]}"
            text = text.replace("#", span, 1)
        rows.append((text, sum(count for _, count in members)))
    return sorted(rows, key=lambda row: -row[1])


def diagnose_failures(results: list[TrialResult], stage: str) -> dict | None:
    """Who lost each failed ``stage``, from the energies ``diagnose`` records.

    Returns None when no trial recorded them; else counts of failures where a feasible
    demonstrator pose scored lower than the executed one (``sampler``: a better pose by
    the model's own measure was not found), none did (``model``: the model prefers its
    failing choice), or none was feasible (``no_expert``).
    """
    ran = [r for r in results if getattr(r, f"{stage}_energy") is not None]
    if not ran:
        return None
    failed = [r for r in ran if not getattr(r, f"{stage}_success")]
    expert = [r for r in failed if getattr(r, f"{stage}_expert_energy") is not None]
    sampler = sum(
        getattr(r, f"{stage}_expert_energy") < getattr(r, f"{stage}_energy") for r in expert
    )
    return {
        "failures": len(failed),
        "sampler": sampler,
        "model": len(expert) - sampler,
        "no_expert": len(failed) - len(expert),
    }


# the target's start pose, by its axis from straight up (TrialResult.start_tilt_deg):
# below the first bound standing, then on its side, above the second upside down
START_POSES = ("standing", "on its side", "upside down")
START_TILT_BOUNDS_DEG = (45.0, 135.0)


def by_start_pose(results: list[TrialResult]) -> list[dict]:
    """Pick and total success per start pose (:data:`START_POSES`, each on the table, then
    on a support), over the trials that recorded their start: in ``pose`` and ``full`` the
    target may lie on its side or stand on a support, and the rates differ by far more
    than the intervals."""
    groups: dict[tuple[int, bool], list[TrialResult]] = defaultdict(list)
    for result in results:
        if result.start_tilt_deg is not None:
            pose = bisect.bisect_right(START_TILT_BOUNDS_DEG, result.start_tilt_deg)
            groups[pose, bool(result.on_support)].append(result)
    rows = []
    for (pose, on_support), members in sorted(groups.items()):
        where = "on a support" if on_support else "on the table"
        rows.append(
            {
                "start_pose": f"{START_POSES[pose]}, {where}",
                "pick": _rate(sum(r.pick_success for r in members), len(members)),
                "total": _rate(sum(r.success for r in members), len(members)),
            }
        )
    return rows


def summarize(results: list[TrialResult]) -> dict:
    """Pick, place (given a successful pick) and total success, median times, failure
    reasons, and the ``diagnose`` counts where recorded."""
    picks = sum(r.pick_success for r in results)
    reasons = Counter(
        r.pick_reason if not r.pick_success else r.place_reason for r in results if not r.success
    )
    diagnosis = {stage: diagnose_failures(results, stage) for stage in ("pick", "place")}
    return {
        "pick": _rate(picks, len(results)),
        "place": _rate(sum(r.place_success for r in results), picks),
        "total": _rate(sum(r.success for r in results), len(results)),
        "median_pick_time_s": _median([r.pick_time_s for r in results]),
        "median_place_time_s": _median([r.place_time_s for r in results]),
        "failure_reasons": dict(reasons.most_common()),
        "pick_by": sorted({r.pick_by for r in results}),
        # trials in which the planner accepted none of a stage's first poses and asked again
        "replanned": {
            "pick": sum(r.pick_replans > 0 for r in results),
            "place": sum(r.place_replans > 0 for r in results),
        },
        "diagnosis": {stage: d for stage, d in diagnosis.items() if d is not None},
        "by_start_pose": by_start_pose(results),
    }


def _cell(rate: dict) -> str:
    low, high = rate["ci95"]
    return f"{rate['rate']:.2f} [{low:.2f}, {high:.2f}] ({rate['successes']}/{rate['trials']})"


def _diagnosis_lines(summary: dict) -> list[str]:
    if not summary["diagnosis"]:
        return []
    lines = [
        "",
        "Who lost the failures, by the model's own energies (lower is better) of the pose it "
        "executed and of the best of the scripted demonstrator's feasible poses for the same "
        "scene:",
        "",
        "| stage | failures | a demonstrator pose lower: the sampler missed it "
        "| none lower: the model prefers its choice | no feasible demonstrator pose |",
        "|---|---|---|---|---|",
    ]
    for stage, d in summary["diagnosis"].items():
        lines.append(
            f"| {stage} | {d['failures']} | {d['sampler']} | {d['model']} | {d['no_expert']} |"
        )
    return lines


def _start_pose_lines(summary: dict) -> list[str]:
    rows = summary["by_start_pose"]
    if len(rows) < 2:  # one start pose for every trial says nothing the totals do not
        return []
    return [
        "",
        "| target's start pose | pick [95% CI] | total [95% CI] |",
        "|---|---|---|",
        *[f"| {r['start_pose']} | {_cell(r['pick'])} | {_cell(r['total'])} |" for r in rows],
    ]


def _replan_lines(header: dict, summary: dict) -> list[str]:
    if "replans" not in header:
        return []
    counts = summary["replanned"]
    return [
        "",
        f"Up to {header['replans']} replans per stage (new sampler seeds while the planner "
        f"accepts no pose): pick replanned in {counts['pick']} trials, place in "
        f"{counts['place']}.",
    ]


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
        f"{len(results)} trials, seeds {header['seeds'][0]}..{header['seeds'][-1]}"
        + (f", started {header['started_utc']} (UTC)." if "started_utc" in header else "."),
        "",
        "| stage | success [95% CI] |",
        "|---|---|",
        f"| pick{' (expert)' if summary['pick_by'] == ['expert'] else ''} | "
        f"{_cell(summary['pick'])} |",
        f"| place (given pick) | {_cell(summary['place'])} |",
        f"| **total** | **{_cell(summary['total'])}** |",
        *_start_pose_lines(summary),
        "",
        f"Median inference time, pick / place: {time_text}.",
        *_replan_lines(header, summary),
        "",
        "| failure reason | trials |",
        "|---|---|",
        *[
            f"| {reason} | {count} |"
            for reason, count in group_reasons(summary["failure_reasons"])
        ],
        *_diagnosis_lines(summary),
        "",
        *[f"![trial]({p.name})" for p in sorted(out_dir.glob("trial_*.png"))],
    ]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")
    return summary
