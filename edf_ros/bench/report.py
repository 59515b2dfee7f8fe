"""bench.md (tables) and bench.png (time vs raw scene size and vs pose samples)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["write_markdown", "write_plot"]


def _fmt(summary: dict | None, scale: float, digits: int) -> str:
    """``median (min-max)`` of a summary, times ``scale``; '-' when absent."""
    if not summary:
        return "-"
    text = f"{scale * summary['median']:.{digits}f}"
    if "min" in summary and summary.get("n", 1) > 1:
        text += f" ({scale * summary['min']:.{digits}f}-{scale * summary['max']:.{digits}f})"
    return text


def _ms(summary: dict | None) -> str:
    return _fmt(summary, 1000.0, 1)


def _s(summary: dict | None) -> str:
    return _fmt(summary, 1.0, 2)


def write_plot(report: dict, path: Path) -> None:
    """Two log-log panels: pick time vs raw scene points, and vs pose samples."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scaling = report["scaling"]
    figure, axes = plt.subplots(1, 2, figsize=(10, 4))
    size_rows = scaling["scene_size"]["rows"]
    x = [r["raw_points"] for r in size_rows]
    for key, label in (("total", "total"), ("perception", "decode+crop+downsample"),
                       ("encode_scene", "scene encoding"), ("sampling", "sampling")):  # fmt: skip
        axes[0].loglog(x, [r[key]["median"] for r in size_rows], "o-", label=label)
    axes[0].set_xlabel("raw scene points")
    axes[0].set_ylabel("seconds (median)")
    axes[0].set_title(f"pick vs scene size (slope {_slope(scaling['scene_size']['total'])})")
    sample_rows = scaling["samples"]["rows"]
    x = [r["samples"] for r in sample_rows]
    for key in ("total", "sampling"):
        axes[1].loglog(x, [r[key]["median"] for r in sample_rows], "o-", label=key)
    axes[1].set_xlabel("pose samples (chains)")
    axes[1].set_title(f"pick vs samples (slope {_slope(scaling['samples']['total'])})")
    for axis in axes:
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=8)
    steps = scaling["schedule"]
    figure.suptitle(
        f"edf bench ({report['mode']}): MH {steps['mh_steps']}, Langevin "
        f"{steps['langevin_steps']}, refine {steps['refine_steps']} steps; "
        f"load {report['load_average']['start'][0]}",
        fontsize=9,
    )
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def _slope(fit: dict) -> str:
    return "-" if fit["loglog_slope"] is None else f"{fit['loglog_slope']:.2f}, {fit['growth']}"


def write_markdown(report: dict, path: Path, plot_name: str | None) -> None:
    m = report["machine"]
    lines = [
        f"# edf bench ({report['mode']}), {report['date']}",
        "",
        f"Machine: {m['cpu_model']}, {m['logical_cores']} logical cores, torch {m['torch']} "
        f"with {m['torch_threads']} threads, device {report['device']}. Load average "
        f"(1/5/15 min) {report['load_average']['start']} at the start, "
        f"{report['load_average']['end']} at the end: other work on this machine shows "
        "up in every figure. Models: " + report["models"] + ".",
        "",
        "Figures are medians with (min-max) over the repeats, after a warm-up.",
        "",
        "Model construction (e3nn modules, once per process): "
        + ", ".join(
            f"{name} {seconds:.1f} s"
            for name, seconds in report["section_seconds"].items()
            if name.startswith("build")
        )
        + ".",
        "",
    ]
    lines += _inference_table(report)
    lines += _schedule_table(report)
    lines += _perception_table(report)
    lines += _scaling_tables(report, plot_name)
    lines += _training_table(report)
    lines += _ros_table(report)
    if report.get("notes"):
        lines += ["## Notes", ""] + [f"- {note}" for note in report["notes"]] + [""]
    path.write_text("\n".join(lines))


def _inference_table(report: dict) -> list[str]:
    default = report["inference"]["default"]
    lines = [
        "## Inference per stage, default schedule (ms)",
        "",
        "| stage | encode scene | encode grasp | chain start | MH | Langevin | refine | merge"
        " | total |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for stage, t in default.items():
        cells = [_ms(t[k]) for k in ("encode_scene", "encode_grasp", "init", "mh",
                                       "langevin", "refine", "merge", "total")]  # fmt: skip
        lines.append(f"| {stage} | " + " | ".join(cells) + " |")
    return lines + [""]


def _schedule_table(report: dict) -> list[str]:
    schedules = report["schedules"]
    lines = [
        f"## Default vs the paper's schedule and model size (s; paper runs {schedules['mode']})",
        "",
        "| configuration | model | schedule | pick total | place total | pick x | place x |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, entry in schedules["configurations"].items():
        ratios = schedules["ratios_to_default"].get(name)
        pick_x = f"{ratios['pick']['total']:.2f}" if ratios else "1"
        place_x = f"{ratios['place']['total']:.2f}" if ratios else "1"
        lines.append(
            f"| {name} | {entry['model']} | {entry['schedule']} | "
            f"{_s(entry['result']['pick']['total'])} | {_s(entry['result']['place']['total'])} "
            f"| {pick_x} | {place_x} |"
        )
    lines += [
        "",
        "Paper (Ryu et al. 2023, Table III, on a GPU): pick 5.1-5.2 s, place 8.3-11.5 s. "
        "The authors' code on a machine like this one: pick 9.4-9.8 s, place 13.8-14.9 s.",
        "",
    ]
    return lines


def _perception_table(report: dict) -> list[str]:
    lines = [
        "## PointCloud2 decode + crop + downsample (ms)",
        "",
        "| raw points | after voxels | decode | crop + downsample | total |",
        "|---|---|---|---|---|",
    ]
    for row in report["perception"]:
        lines.append(
            f"| {row['raw_points']} | {row['downsampled_points']} | {_ms(row['decode'])} | "
            f"{_ms(row['crop_downsample'])} | {_ms(row['total'])} |"
        )
    return lines + [""]


def _scaling_tables(report: dict, plot_name: str | None) -> list[str]:
    scaling = report["scaling"]
    steps = scaling["schedule"]
    lines = [
        "## Scaling (pick; s, peak RSS MB)",
        "",
        f"Schedule: default with MH {steps['mh_steps']}, Langevin {steps['langevin_steps']}, "
        f"refine {steps['refine_steps']} steps; {steps['num_chains']} chains unless varied. "
        f"Memory: {report['peak_memory_method']}.",
        "",
        "| raw points | after voxels | perception | encode | sampling | total | peak RSS |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in scaling["scene_size"]["rows"]:
        lines.append(
            f"| {r['raw_points']} | {r['downsampled_points']} | {_s(r['perception'])} | "
            f"{_s(r['encode_scene'])} | {_s(r['sampling'])} | {_s(r['total'])} | "
            f"{r['peak_rss_mb']:.0f} |"
        )
    fits = scaling["scene_size"]
    lines += [
        "",
        f"Growth with raw scene size: total {_slope(fits['total'])}; decode+crop+downsample "
        f"{_slope(fits['perception'])}; peak RSS {_slope(fits['peak_rss'])} (log-log slopes).",
        "",
        "| samples | sampling | total | peak RSS | RSS growth during the run |",
        "|---|---|---|---|---|",
    ]
    for r in scaling["samples"]["rows"]:
        lines.append(
            f"| {r['samples']} | {_s(r['sampling'])} | {_s(r['total'])} | "
            f"{r['peak_rss_mb']:.0f} | {r['peak_rss_delta_mb']:.0f} |"
        )
    fits = scaling["samples"]
    lines += [
        "",
        f"Growth with samples: total {_slope(fits['total'])}; sampling "
        f"{_slope(fits['sampling'])}; RSS growth {_slope(fits['peak_rss_delta'])}.",
        "",
    ]
    if plot_name:
        lines += [f"![time vs scene size and samples]({plot_name})", ""]
    return lines


def _training_table(report: dict) -> list[str]:
    training = report["training"]
    if "error" in training:
        return ["## Training", "", training["error"], ""]
    lines = [
        f"## Training ({training['task']}, {training['demos']} demos)",
        "",
        "| stage | recipe | estimator | s / iteration | iterations x restarts | finished "
        "model (extrapolated) |",
        "|---|---|---|---|---|---|",
    ]
    for stage, t in training["stages"].items():
        lines.append(
            f"| {stage} | {t.get('recipe', 'config/')} | {t['estimator']} | "
            f"{_s(t['seconds_per_iteration'])} | "
            f"{t['configured_iterations']} x {t.get('restarts', 1)} | "
            f"{t['finished_model_s_extrapolated'] / 60:.1f} min |"
        )
    lines += [
        "",
        f"Both stages, extrapolated from {t['iterations_timed']} timed iteration(s) each: "
        f"{training['finished_task_s_extrapolated'] / 60:.1f} min per task "
        "(the authors' code: about 33 h per task on this kind of machine).",
        "",
    ]
    return lines


def _ros_table(report: dict) -> list[str]:
    ros = report.get("ros")
    if not ros:
        return []
    if "error" in ros:
        return ["## ROS (infer_node)", "", f"Not measured: {ros['error']}", ""]
    lines = [
        "## ROS (infer_node, real processes on loopback)",
        "",
        f"Start-up until a client sees `/infer_node/sample_poses`: "
        f"{ros['startup_until_service_seen_s']:.2f} s (goal: under 5 s; 'ready' logged after "
        f"{ros['startup_until_ready_log_s']:.2f} s). Peak RSS {ros['peak_rss_mb']:.0f} MB. "
        f"Schedule '{ros['sampler']}', {ros['request_scene_points']} raw scene points and "
        f"{ros['request_grasp_points']} grasp points in every request.",
        "",
        "| stage | calls ok | round trip (ms) | inference (ms) | ROS overhead (ms) |",
        "|---|---|---|---|---|",
    ]
    for stage, t in ros["stages"].items():
        lines.append(
            f"| {stage} | {t['successes']}/{t['calls']} | {_ms(t['round_trip'])} | "
            f"{_ms(t['inference'])} | {_ms(t['ros_overhead'])} |"
        )
    lines += ["", f"Overhead: {ros['overhead_note']}.", ""]
    others = ros.get("other_nodes", {})
    if others:
        lines += [
            "| other node | start-up until 'ready' (s) | peak RSS (MB) | ready means |",
            "|---|---|---|---|",
        ]
        for name, r in others.items():
            if "error" in r:
                lines.append(f"| {name} | not measured: {r['error'].splitlines()[0]} | | |")
            else:
                lines.append(
                    f"| {name} | {r['startup_until_ready_log_s']:.2f} | "
                    f"{r['peak_rss_mb']:.0f} | {r['ready_means']} |"
                )
        lines.append("")
    return lines
