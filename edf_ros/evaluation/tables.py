"""The paper's result tables, regenerated from this project's evaluation reports.

Only the published figures listed in ../shared/FACTS.md are printed beside
ours; a cell whose published value we do not have says so instead of guessing.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["PAPER", "report_name", "write_tables"]

SCENARIOS = ("upright", "pose", "instance", "distractor", "full")
TASKS = ("mug", "bowl", "bottle")
DEMO_MODES = ("fixed", "rim", "rim_or_handle")

# Ryu et al. 2023: total success in the unseen instance + pose + distractor setting, and
# Table III's type-0 ablation and GPU inference times (seconds).
PAPER = {
    ("edf", "full"): {"mug": 0.95, "bowl": 0.95, "bottle": 0.95},
    ("type0", "full"): {"mug": 0.65, "bowl": 0.57, "bottle": 0.63},
    "pick_time_s": "5.1-5.2",
    "place_time_s": "8.3-11.5",
}


def report_name(task: str, scenario: str, variant: str = "edf", mode: str = "rim") -> str:
    """Folder name of one evaluation under the reports directory."""
    return f"{task}_{scenario}_{variant}_{mode}"


def _summary(reports: Path, name: str) -> dict | None:
    path = reports / name / "report.json"
    return json.loads(path.read_text())["summary"] if path.exists() else None


def _ours(summary: dict | None) -> str:
    if summary is None:
        return "not run"
    total = summary["total"]  # the trial count too: cells may differ in it
    return (
        f"{total['rate']:.2f} [{total['ci95'][0]:.2f}, {total['ci95'][1]:.2f}], "
        f"n = {total['trials']}"
    )


def _paper(variant: str, scenario: str, task: str) -> str:
    value = PAPER.get((variant, scenario), {}).get(task)
    return f"{value:.2f}" if value is not None else "—"


def write_tables(reports: Path) -> str:
    """Markdown of Tables II, III and IV from the reports found; also written to tables.md."""
    lines = [
        "# EDF results: this project vs the paper",
        "",
        "Ours: total success (pick then place), 95% Wilson interval, number of trials. "
        "Paper: Ryu et al. 2023, GPU, 100 trials; '—' where the published value is not in "
        "our notes.",
        "",
        "## Table II: scenarios x tasks (EDF, rim demonstrations)",
        "",
        "| scenario | " + " | ".join(f"{t} (ours) | {t} (paper)" for t in TASKS) + " |",
        "|---" * (1 + 2 * len(TASKS)) + "|",
    ]
    for scenario in SCENARIOS:
        cells = []
        for task in TASKS:
            cells += [
                _ours(_summary(reports, report_name(task, scenario))),
                _paper("edf", scenario, task),
            ]
        lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Table III: EDF vs the type-0 ablation, scenario `full`",
        "",
        "| task | EDF (ours) | EDF (paper) | type-0 (ours) | type-0 (paper) | "
        "pick / place time, ours (2 CPU cores) | paper (GPU) |",
        "|---|---|---|---|---|---|---|",
    ]
    for task in TASKS:
        edf = _summary(reports, report_name(task, "full"))
        type0 = _summary(reports, report_name(task, "full", "type0"))
        times = "not run"
        if edf is not None and edf["median_pick_time_s"] is not None:
            place = edf["median_place_time_s"]
            times = f"{edf['median_pick_time_s']:.2f} s / " + (
                "n/a" if place is None else f"{place:.2f} s"
            )
        lines.append(
            f"| {task} | {_ours(edf)} | {_paper('edf', 'full', task)} | {_ours(type0)} | "
            f"{_paper('type0', 'full', task)} | {times} | "
            f"{PAPER['pick_time_s']} s / {PAPER['place_time_s']} s |"
        )
    lines += [
        "",
        "## Table IV: mug, by demonstration mode, scenario `full`",
        "",
        "| demonstrations | ours |",
        "|---|---|",
    ]
    for mode in DEMO_MODES:
        lines.append(
            f"| {mode} | {_ours(_summary(reports, report_name('mug', 'full', 'edf', mode)))} |"
        )
    text = "\n".join(lines) + "\n"
    (reports / "tables.md").write_text(text)
    return text
