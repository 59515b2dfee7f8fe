"""``edf bench``: speed, memory and scaling of the whole pipeline, next to the paper's schedule.

:func:`run_bench` measures (see :mod:`edf_ros.bench.core`) and returns one plain
dict, which :func:`write_report` saves as ``bench.json``, ``bench.md`` and
``bench.png``. The ROS measurements (:mod:`edf_ros.bench.ros`) start infer_node
and a client as real processes on loopback; nothing here imports rclpy.
"""

from __future__ import annotations

import datetime
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

from edf_ros.bench.config import BenchConfig, ScalingSteps
from edf_ros.bench.core import (
    measure_inference,
    measure_perception,
    measure_scaling,
    measure_schedules,
    measure_training,
)
from edf_ros.bench.inputs import checkpoint_folder, models_for, simulated_observation
from edf_ros.bench.stats import PEAK_MEMORY_METHOD, load_average, machine_description
from edf_ros.perception import CloudProcessor, PerceptionConfig
from edf_ros.policy import EDFPolicy, load_sampler_config

__all__ = ["BenchConfig", "ScalingSteps", "load_bench_config", "run_bench", "write_report"]

FORMAT_VERSION = 1


def load_bench_config(mode: str, path: str | os.PathLike | None = None) -> BenchConfig:
    """The ``quick`` or ``full`` section of ``config/bench.yaml`` (or ``path``)."""
    from edf_ros.config import load_config
    from edf_ros.paths import config_path

    return load_config(BenchConfig, path or config_path("bench.yaml"), mode)


def _log(message: str) -> None:
    print(f"[edf bench {time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def _section(report: dict, name: str, fn, *args, **kwargs):
    """Run one measurement; its wall time goes into ``report['section_seconds']``."""
    start = time.perf_counter()
    value = fn(*args, **kwargs)
    seconds = time.perf_counter() - start
    report["section_seconds"][name] = seconds
    _log(f"{name}: {seconds:.1f} s (load {load_average()[0]})")
    return value


def run_bench(
    config: BenchConfig,
    mode: str = "full",
    device: str = "cpu",
    task: str = "mug",
    ros: bool = True,
    seed: int = 0,
) -> dict:
    """Every measurement of one benchmark run, as plain data (seconds, MB).

    Args:
        config: sizes and repeats (``load_bench_config('quick' | 'full')``).
        mode: the name recorded in the report.
        device: 'cpu' or 'cuda' (the models move there; clouds and poses follow them).
        task: the task whose scene, demos and shipped models are used.
        ros: also measure infer_node as a process (needs the ROS wheels).
        seed: the simulated scene's seed.
    """
    report: dict = {
        "format_version": FORMAT_VERSION,
        "mode": mode,
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "device": device,
        "machine": machine_description(),
        "load_average": {"start": load_average()},
        "config": _plain(config),
        "peak_memory_method": PEAK_MEMORY_METHOD,
        "section_seconds": {},
        "notes": [],
    }
    cores = report["machine"]["affinity_cores"] or report["machine"]["logical_cores"] or 1
    if report["load_average"]["start"][0] > cores and torch.get_num_threads() > 1:
        report["notes"].append(
            f"load {report['load_average']['start'][0]} above {cores} cores with "
            f"{torch.get_num_threads()} torch threads: on this shared 2-core machine such "
            "runs were 3-10x slower than --threads 1 (threads wait on each other)"
        )
    start = time.perf_counter()
    raw_scene, raw_grasp, about = _section(
        report, "simulated scene", simulated_observation, task, seed
    )
    report["observation"] = about
    spacing = about["scene_voxel_m"]
    processor = CloudProcessor(PerceptionConfig())
    scene, grasp = processor.scene(raw_scene), processor.grasp(raw_grasp)
    report["observation"].update(
        {"scene_points_model": len(scene), "grasp_points_model": len(grasp)}
    )
    (models, source) = _section(report, "build models", models_for, task, seed=seed)
    paper_models = None
    if config.paper_model:
        paper_models, _ = _section(
            report, "build paper-size models", models_for, task, config.paper_encoder_layers,
            seed=seed,
        )  # fmt: skip
    else:
        report["notes"].append(
            "the paper's model size was not built (quick): no 'paper' configuration"
        )
    for group in (models, paper_models or {}):
        for model in group.values():
            model.to(device)
    report["models"] = source
    default, paper = load_sampler_config("default"), load_sampler_config("paper")
    report["schedules_used"] = {"default": _plain(default), "paper": _plain(paper)}
    report["perception"] = _section(
        report, "perception", measure_perception, raw_scene, config.scene_sizes,
        config.perception_repeats, processor, spacing,
    )  # fmt: skip
    policy = EDFPolicy(models, default)
    default_result = _section(
        report, "inference (default)", measure_inference, policy, scene, grasp, config.repeats
    )
    report["inference"] = {"default": default_result}
    report["schedules"] = _section(
        report, "paper schedule and model", measure_schedules, models, paper_models, default,
        paper, scene, grasp, config, default_result,
    )  # fmt: skip
    if config.paper_schedule == "extrapolated":
        report["notes"].append(
            "paper schedule not run (quick): its sampling times are the default run's "
            "per-step costs times the paper's step counts"
            + ("; the paper model's encoders are measured" if config.paper_model else "")
        )
    report["scaling"] = _section(
        report, "scaling", measure_scaling, policy, raw_scene, processor, config, spacing
    )
    steps = config.scaling_steps
    if (steps.mh_steps, steps.langevin_steps, steps.refine_steps) != (
        default.mh_steps, default.langevin_steps, default.refine_steps,
    ):  # fmt: skip
        report["notes"].append(
            "scaling runs use a shortened default schedule (see scaling.schedule) to fit "
            "the time budget"
        )
    report["notes"].append(
        "a raw scene resampled on the same surfaces keeps about the same number of points "
        "after the 1.7 cm voxels: raw size mostly costs decode + crop + downsample"
    )
    report["training"] = _section(report, "training", measure_training, task, config)
    report["notes"].append(
        "training: 'finished model' times are extrapolated (median seconds per iteration "
        "times the configured iterations), not measured"
    )
    if ros and config.ros_calls:
        report["ros"] = _section(report, "ros", _ros, models, source, raw_scene, raw_grasp,
                                 config, spacing)  # fmt: skip
    report["load_average"]["end"] = load_average()
    report["total_seconds"] = time.perf_counter() - start
    return report


def _ros(models, source, raw_scene, raw_grasp, config: BenchConfig, spacing: float) -> dict:
    try:
        import edf_interfaces.srv  # noqa: F401 - fails early where the interfaces are missing
        from edf_ros.bench.inputs import resample_surface
        from edf_ros.bench.ros import NODE_PARAMS, measure_infer_node, measure_node_startup
    except ImportError as error:
        return {"error": f"ROS wheels or edf_interfaces not importable ({error})"}
    with tempfile.TemporaryDirectory(prefix="edf_bench_") as folder:
        folder = Path(folder)
        shipped = Path(source)
        checkpoints = (
            shipped
            if shipped.is_dir()
            else checkpoint_folder({s: m.cpu() for s, m in models.items()}, folder / "models")
        )
        scene = resample_surface(raw_scene, config.ros_raw_points, spacing, seed=1)
        # A domain of the bench's own (1..101, the portable range), next to the caller's.
        base = int(os.environ.get("ROS_DOMAIN_ID", os.getpid() % 101))
        domain = 1 + (base + 37) % 101
        try:
            result = measure_infer_node(
                checkpoints, scene, raw_grasp, config.ros_calls, config.ros_sampler,
                folder, domain, torch.get_num_threads(),
            )  # fmt: skip
        except RuntimeError as error:
            return {"error": str(error)}
        result["other_nodes"] = {}
        for name in NODE_PARAMS:
            try:
                result["other_nodes"][name] = measure_node_startup(name, domain)
            except RuntimeError as error:
                result["other_nodes"][name] = {"error": str(error)}
        return result


def _plain(config) -> dict:
    from edf_ros.config import config_to_dict

    return config_to_dict(config)


def write_report(report: dict, out_dir: str | os.PathLike) -> dict[str, Path]:
    """bench.json, bench.md and bench.png in ``out_dir``; returns their paths."""
    from edf_ros.bench.report import write_markdown, write_plot

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "bench.json", "markdown": out / "bench.md", "plot": out / "bench.png"}
    paths["json"].write_text(json.dumps(report, indent=2))
    try:
        write_plot(report, paths["plot"])
        plot = paths["plot"].name
    except ImportError as error:
        report["notes"].append(f"no plot: {error}")
        paths.pop("plot")
        plot = None
    write_markdown(report, paths["markdown"], plot)
    return paths
