"""The paper's result tables, regenerated from this project's evaluation reports.

Only the published figures listed in ../shared/FACTS.md are printed beside
ours; a cell whose published value we do not have says so instead of guessing.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["PAPER", "plot_tables", "report_name", "write_tables"]

SCENARIOS = ("upright", "pose", "instance", "distractor", "full")
GOAL_RATE = 0.97  # the project's goal for `full` (the paper reached 0.95)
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
    plot_tables(reports, reports / "tables.png")
    lines += ["", "![Tables II-IV as bars](tables.png)"]
    text = "\n".join(lines) + "\n"
    (reports / "tables.md").write_text(text)
    return text


def _bars(axis, groups, series, reports, paper=None, ticks=None):
    """Grouped bars of total success with their 95% intervals; ``series`` maps a label to
    ``cell(group) -> report name``; ``paper(label, group)`` the published value or None;
    ``ticks`` the groups' names on the axis. A cell not run is marked, not drawn as zero."""
    width = 0.8 / len(series)
    for index, (label, cell) in enumerate(series.items()):
        for position, group in enumerate(groups):
            x = position + (index - (len(series) - 1) / 2) * width
            summary = _summary(reports, cell(group))
            colour = f"C{index}"
            if summary is None:
                axis.text(x, 0.02, "not run", rotation=90, ha="center", va="bottom", fontsize=7)
            else:
                total = summary["total"]
                low, high = total["ci95"]
                axis.bar(x, total["rate"], width * 0.9, color=colour, label=label)
                axis.errorbar(
                    x, total["rate"], [[total["rate"] - low], [high - total["rate"]]],
                    color="black", capsize=2, lw=0.8,
                )  # fmt: skip
            published = paper(label, group) if paper else None
            if published is not None:
                axis.plot(x, published, marker="_", ms=14, mew=2, color="black")
    handles, labels = axis.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    axis.legend(unique.values(), unique.keys(), fontsize=7, loc="lower left")
    axis.set_xticks(range(len(groups)), ticks or groups, fontsize=8)
    axis.set_ylim(0, 1.05)
    axis.axhline(GOAL_RATE, color="grey", ls="--", lw=0.8)


def plot_tables(reports: Path, path: Path) -> Path:
    """Tables II-IV as bar charts (total success, 95% intervals, the paper's figures as
    black ticks where we have them, the 0.97 goal dashed), one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 3, figsize=(13, 3.6), gridspec_kw={"width_ratios": [5, 3, 1.8]})
    table_ii = {task: (lambda s, t=task: report_name(t, s)) for task in TASKS}
    _bars(
        axes[0], SCENARIOS, table_ii, reports,
        lambda task, scenario: PAPER.get(("edf", scenario), {}).get(task),
    )  # fmt: skip
    axes[0].set(title="Table II: scenarios x tasks", ylabel="total success")
    table_iii = {
        "EDF": lambda task: report_name(task, "full"),
        "type-0": lambda task: report_name(task, "full", "type0"),
    }
    variants = {"EDF": "edf", "type-0": "type0"}
    _bars(
        axes[1], TASKS, table_iii, reports,
        lambda label, task: PAPER.get((variants[label], "full"), {}).get(task),
    )  # fmt: skip
    axes[1].set_title("Table III: EDF vs type-0 (full)")
    table_iv = {"mug": lambda mode: report_name("mug", "full", "edf", mode)}
    _bars(axes[2], DEMO_MODES, table_iv, reports, ticks=[m.replace("_", " ") for m in DEMO_MODES])
    axes[2].set_title("Table IV: mug demos (full)")
    figure.text(
        0.99, 0.01, "ours: bars with 95% intervals; paper: black ticks; goal 0.97: dashed",
        ha="right", fontsize=7,
    )  # fmt: skip
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path
