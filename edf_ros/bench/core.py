"""The measurements of ``edf bench``: each function returns plain data for bench.json.

Times are seconds (``summarize``: median, min, max, quartiles, values). Everything
runs in this process on the CPU (or ``device``) except the ROS measurements
(:mod:`edf_ros.bench.ros`), which start real processes.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

from edf_ros.bench.config import BenchConfig
from edf_ros.bench.inputs import parameter_count, resample_surface
from edf_ros.bench.stats import PeakMemory, growth, summarize
from edf_ros.geometry import PointCloud
from edf_ros.perception import CloudProcessor
from edf_ros.policy import STAGES, EDFPolicy
from edf_ros.sampling import SamplerConfig

__all__ = [
    "TINY_STEPS",
    "measure_inference",
    "measure_perception",
    "measure_schedules",
    "measure_scaling",
    "measure_training",
    "with_steps",
]

STEP_KEYS = {"mh": "mh_steps", "langevin": "langevin_steps", "refine": "refine_steps"}
TINY_STEPS = {"mh_steps": 3, "langevin_steps": 2, "refine_steps": 2}
"""A few steps of each kind: warm-up runs touch every code path at little cost."""


def with_steps(sampler: SamplerConfig, **changes) -> SamplerConfig:
    return dataclasses.replace(sampler, **changes)


def _codec():
    """The PointCloud2 codec, or None where the ROS message wheels are not installed."""
    try:
        from edf_ros.ros.pointcloud2 import cloud_to_msg, msg_to_cloud
    except ImportError:
        return None
    return cloud_to_msg, msg_to_cloud


def _timed(fn: Callable[[], object]) -> tuple[float, object]:
    start = time.perf_counter()
    value = fn()
    return time.perf_counter() - start, value


def measure_perception(
    raw_scene: PointCloud,
    sizes: list[int],
    repeats: int,
    processor: CloudProcessor,
    spacing_m: float,
) -> list[dict]:
    """PointCloud2 decode, then crop + voxel downsample, per raw scene size."""
    codec = _codec()
    rows = []
    for size in sizes:
        cloud = resample_surface(raw_scene, size, spacing_m, seed=size)
        msg = codec[0](cloud) if codec else None
        decode, process, total = [], [], []
        for i in range(repeats + 1):
            t_decode, decoded = _timed(lambda: codec[1](msg)) if codec else (0.0, cloud)  # noqa: B023
            t_process, processed = _timed(lambda: processor.scene(decoded))  # noqa: B023
            if i:  # the first run is the warm-up
                decode.append(t_decode)
                process.append(t_process)
                total.append(t_decode + t_process)
        rows.append(
            {
                "raw_points": size,
                "message_bytes": len(msg.data) if codec else None,
                "downsampled_points": len(processed),
                "decode": summarize(decode) if codec else None,
                "crop_downsample": summarize(process),
                "total": summarize(total),
            }
        )
    return rows


def measure_inference(
    policy: EDFPolicy,
    scene: PointCloud,
    grasp: PointCloud,
    repeats: int,
    seed: int = 0,
    warmup: bool = True,
) -> dict:
    """End-to-end ``policy.infer`` per stage with its per-step timings, after a warm-up.

    Returns:
        ``{stage: {timing name: summary}}`` with the names of ``PoseCandidates.timings``
        (encode_scene, encode_grasp, mh, langevin, refine, merge, total), plus
        ``peak_rss_mb`` and ``candidates`` per stage.
    """
    if warmup:
        tiny = EDFPolicy(policy.models, with_steps(policy.sampler, **TINY_STEPS))
        for stage in STAGES:
            tiny.infer(stage, scene, grasp, seed=seed)
    result = {}
    for stage in STAGES:
        runs, peaks, found = [], [], []
        for i in range(repeats):
            with PeakMemory() as peak:
                candidates = policy.infer(stage, scene, grasp, seed=seed + i)
            runs.append(candidates.timings)
            peaks.append(peak.peak_mb)
            found.append(len(candidates.poses))
        stage_result = {key: summarize([r[key] for r in runs]) for key in runs[0]}
        stage_result["peak_rss_mb"] = max(peaks)
        stage_result["candidates"] = found
        result[stage] = stage_result
    return result


def _extrapolate(measured: dict, default: SamplerConfig, target: SamplerConfig) -> dict:
    """Per-step costs of ``measured`` (a ``measure_inference`` result under ``default``)
    times the step counts of ``target``: an estimate, not a measurement."""
    result = {}
    for stage, timings in measured.items():
        estimate = {
            "encode_scene": timings["encode_scene"]["median"],
            "encode_grasp": timings["encode_grasp"]["median"],
            "merge": timings["merge"]["median"],
        }
        for key, steps in STEP_KEYS.items():
            per_step = timings[key]["median"] / max(getattr(default, steps), 1)
            estimate[key] = per_step * getattr(target, steps)
        estimate["total"] = sum(estimate.values())
        result[stage] = {key: {"median": value} for key, value in estimate.items()}
    return result


def measure_schedules(
    models: dict,
    paper_models: dict | None,
    default: SamplerConfig,
    paper: SamplerConfig,
    scene: PointCloud,
    grasp: PointCloud,
    config: BenchConfig,
    default_result: dict,
) -> dict:
    """The paper's schedule (default model), and the paper's schedule at the paper's model
    size, next to the default; ratios paper/default of the medians.

    With ``config.paper_schedule == 'extrapolated'`` the paper model's encoders are
    still measured (a few steps of sampling), the sampling is extrapolated per step.
    """
    out: dict = {"mode": config.paper_schedule, "configurations": {}}
    configs = out["configurations"]
    configs["default"] = {"model": "config/model.yaml", "schedule": "default"}
    configs["default"]["result"] = default_result
    paper_model = f"config/model.yaml with {config.paper_encoder_layers} encoder layers"
    measured = config.paper_schedule == "measured"
    if measured:
        result = measure_inference(
            EDFPolicy(models, paper), scene, grasp, config.paper_repeats, warmup=False
        )
        configs["paper_schedule"] = {"schedule": "paper", "result": result}
    else:
        configs["paper_schedule"] = {
            "schedule": "paper (extrapolated from the default run's per-step costs)",
            "result": _extrapolate(default_result, default, paper),
        }
    configs["paper_schedule"]["model"] = "config/model.yaml"
    if paper_models is not None and measured:
        result = measure_inference(
            EDFPolicy(paper_models, paper), scene, grasp, config.paper_repeats
        )
        configs["paper"] = {"model": paper_model, "schedule": "paper", "result": result}
    elif paper_models is not None:
        short = with_steps(default, **TINY_STEPS)
        encoders = measure_inference(
            EDFPolicy(paper_models, short), scene, grasp, config.paper_repeats
        )
        estimate = _extrapolate(default_result, default, paper)
        for stage in STAGES:
            for key in ("encode_scene", "encode_grasp"):
                estimate[stage][key] = encoders[stage][key]
            parts = [v["median"] for k, v in estimate[stage].items() if k != "total"]
            estimate[stage]["total"] = {"median": sum(parts)}
        configs["paper"] = {
            "model": paper_model,
            "schedule": "paper (sampling extrapolated; encoders measured)",
            "result": estimate,
        }
    configs["default"]["parameters"] = {s: parameter_count(models[s]) for s in STAGES}
    if "paper" in configs:
        configs["paper"]["parameters"] = {s: parameter_count(paper_models[s]) for s in STAGES}
    keys = ("encode_scene", "encode_grasp", "mh", "langevin", "refine", "total")
    out["ratios_to_default"] = {
        name: {
            stage: {
                key: _ratio(
                    configs[name]["result"][stage][key]["median"], default_result[stage][key]
                )
                for key in keys
            }
            for stage in STAGES
        }
        for name in configs
        if name != "default"
    }
    return out


def _ratio(value: float, base: dict) -> float | None:
    return value / base["median"] if base["median"] > 1e-9 else None


def measure_scaling(
    policy: EDFPolicy,
    raw_scene: PointCloud,
    processor: CloudProcessor,
    config: BenchConfig,
    spacing_m: float,
) -> dict:
    """Pick inference (decode + crop + downsample + encode + sampling) and peak memory as
    the raw scene grows, and as the number of pose samples grows; log-log slopes."""
    codec = _codec()
    steps = dataclasses.asdict(config.scaling_steps)
    sampler = with_steps(policy.sampler, **steps)
    short = EDFPolicy(policy.models, sampler)
    base_scene = processor.scene(raw_scene)

    def run(cloud_msg, cloud, chains):
        policy_n = EDFPolicy(policy.models, with_steps(sampler, num_chains=chains))
        with PeakMemory() as peak:
            start = time.perf_counter()
            decoded = codec[1](cloud_msg) if codec else cloud
            processed = processor.scene(decoded)
            t_perception = time.perf_counter() - start
            candidates = policy_n.infer("pick", processed, None, seed=0)
            total = time.perf_counter() - start
        return t_perception, candidates.timings, total, peak, len(processed)

    short.infer("pick", base_scene, None, seed=0)  # warm-up
    by_size = []
    for size in config.scene_sizes:
        cloud = resample_surface(raw_scene, size, spacing_m, seed=size)
        msg = codec[0](cloud) if codec else None
        rows = [run(msg, cloud, sampler.num_chains) for _ in range(config.scaling_repeats)]
        by_size.append(_scaling_row("raw_points", size, rows))
    by_samples = []
    base_msg = codec[0](raw_scene) if codec else None
    for count in config.sample_counts:
        rows = [run(base_msg, raw_scene, count) for _ in range(config.scaling_repeats)]
        by_samples.append(_scaling_row("samples", count, rows))
    return {
        "stage": "pick",
        "schedule": {**steps, "num_chains": sampler.num_chains, "base": "default"},
        "scene_size": {"rows": by_size, **_fits(by_size, "raw_points", FITS["scene_size"])},
        "samples": {"rows": by_samples, **_fits(by_samples, "samples", FITS["samples"])},
    }


FITS = {
    "scene_size": {"total": "total", "perception": "perception", "peak_rss": "peak_rss_mb"},
    "samples": {"total": "total", "sampling": "sampling", "peak_rss_delta": "peak_rss_delta_mb"},
}
"""Log-log fits of each scaling axis: fit name -> row key (a summary or a number)."""


def _fits(rows: list[dict], x_key: str, fits: dict[str, str]) -> dict:
    def value(row, key):
        item = row[key]
        return item["median"] if isinstance(item, dict) else max(item, 1e-3)

    x = [row[x_key] for row in rows]
    return {name: growth(x, [value(r, key) for r in rows]) for name, key in fits.items()}


def _scaling_row(name: str, value: int, runs: list) -> dict:
    return {
        name: value,
        "downsampled_points": runs[-1][4],
        "perception": summarize([r[0] for r in runs]),
        "encode_scene": summarize([r[1]["encode_scene"] for r in runs]),
        "sampling": summarize(
            [sum(r[1][k] for k in ("init", "mh", "langevin", "refine", "merge")) for r in runs]
        ),
        "total": summarize([r[2] for r in runs]),
        "peak_rss_mb": max(r[3].peak_mb for r in runs),
        "peak_rss_delta_mb": max(r[3].delta_mb for r in runs),
    }


def training_recipe(task: str, stage: str):
    """The training and model configs of ``stage``: those dumped beside the shipped
    ``models/<task>/`` checkpoint (the recipe that made it, e.g. the bottle's place trains
    twice) when present, else config/train.yaml's and config/model.yaml's sections."""
    from edf_ros.config import load_config
    from edf_ros.model import load_model_config
    from edf_ros.paths import config_path, models_dir
    from edf_ros.training import TrainConfig

    shipped = models_dir() / task
    train_path, model_path = shipped / f"{stage}_train.yaml", shipped / f"{stage}_model.yaml"
    if train_path.exists() and model_path.exists():
        return load_config(TrainConfig, train_path), load_model_config(model_path), str(shipped)
    train = load_config(TrainConfig, config_path("train.yaml"), stage)
    return train, load_model_config(config_path("model.yaml"), stage), "config/"


def measure_training(task: str, config: BenchConfig, sim_profile: str = "default") -> dict:
    """Seconds per training iteration at the stage's recipe (:func:`training_recipe`; a
    few iterations on a few scripted demos) and the time to a finished model,
    extrapolated to the recipe's iterations and restarts."""
    from edf_ros.config import load_config
    from edf_ros.model import EDFModel
    from edf_ros.paths import config_path
    from edf_ros.policy import load_sampler_config
    from edf_ros.sim import SimConfig
    from edf_ros.sim.demos import run_expert
    from edf_ros.training import StageExample, train_stage

    sim = load_config(SimConfig, config_path("sim.yaml"), sim_profile)
    start = time.perf_counter()
    records, seed = [], 0
    while len(records) < config.train_demos and seed < 3 * config.train_demos + 5:
        record, _ = run_expert(task, "upright", seed, "rim", sim)
        if record is not None:
            records.append(record)
        seed += 1
    demo_seconds = time.perf_counter() - start
    if not records:
        return {"error": "the scripted expert produced no demonstration"}
    out = {
        "task": task,
        "demos": len(records),
        "demo_collection_s": demo_seconds,
        "stages": {},
    }
    total_extrapolated = 0.0
    for stage in STAGES:
        train, model_config, recipe = training_recipe(task, stage)
        short = dataclasses.replace(
            train, iterations=config.train_iterations, checkpoint_every=config.train_iterations
        )
        examples = [
            StageExample(r.scene_pick, r.pick_pose)
            if stage == "pick"
            else StageExample(r.scene_place, r.place_pose, r.grasp)
            for r in records
        ]
        sampler = load_sampler_config(train.mcmc_sampler) if train.estimator == "mcmc" else None
        torch.manual_seed(train.seed)
        model = EDFModel(model_config)
        with tempfile.TemporaryDirectory() as folder, PeakMemory() as peak:
            log = train_stage(model, examples, short, Path(folder), stage, sampler, False)
        seconds = [record["seconds"] for record in log[1:]]  # the first is the warm-up
        per_iteration = summarize(seconds)
        # restarts train the stage that many times (their fits add a few seconds of sampling)
        extrapolated = per_iteration["median"] * train.iterations * train.restarts.count
        total_extrapolated += extrapolated
        out["stages"][stage] = {
            "recipe": recipe,
            "estimator": train.estimator,
            "demos_per_iteration": train.demos_per_iteration,
            "iterations_timed": len(seconds),
            "first_iteration_s": log[0]["seconds"],
            "seconds_per_iteration": per_iteration,
            "configured_iterations": train.iterations,
            "restarts": train.restarts.count,
            "finished_model_s_extrapolated": extrapolated,
            "peak_rss_mb": peak.peak_mb,
        }
    out["finished_task_s_extrapolated"] = total_extrapolated
    return out
