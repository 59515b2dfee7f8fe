"""Training a stage several times and keeping the run that fits its demonstrations best.

From ten demonstrations a place model's success swings widely with the training seed
(bottle, one recipe, seven runs: 16 to 45 of 60 places), and the runs that fail in the
simulator already fail on their own demonstrations: there the sampler's best pose meets
the scene otherwise than the demonstration did (tipped, beside the plate). So
``restarts.count`` runs are trained with seeds ``seed``, ``seed + 1``, ..., each is
sampled on every training scene with the inference schedule, and the run whose best poses
meet the scene most as the demonstrations did (median over the demonstrations of
:func:`pose_mismatch_cm`) is kept. The runs live in ``<out>/<stage>_restarts/seed<N>/``;
the chosen one's checkpoint, log and curve are copied to ``<out>/<stage>.pt`` etc.,
``<out>/<stage>_restarts.json`` records every run's fit and ``<out>/<stage>_restarts.png``
shows them."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from edf_ros.atomic import atomic_open
from edf_ros.config import config_to_dict, save_config
from edf_ros.model import EDFModel, load_checkpoint
from edf_ros.policy import EDFPolicy, PolicyError, load_sampler_config
from edf_ros.sampling import SamplerConfig
from edf_ros.training.config import TrainConfig
from edf_ros.training.data import StageExample
from edf_ros.training.trainer import deterministic_algorithms

__all__ = ["demo_fit_cm", "train_best_of"]

# what `<stage>_restarts.json` and each run's `fit.json` hold
FIT_FORMAT_VERSION = 1


def _posed(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return points @ pose[:3, :3].T + pose[:3, 3]


def _chamfer_m(a: np.ndarray, b: np.ndarray, empty_m: float) -> float:
    """Symmetric mean nearest-neighbour distance; ``empty_m`` when one set is empty."""
    if len(a) == 0 or len(b) == 0:
        return 0.0 if len(a) == len(b) else empty_m
    return 0.5 * float(cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def _local_scene(scene: np.ndarray, pose: np.ndarray, near: np.ndarray, radius_m: float):
    """The scene points within ``radius_m`` of any of the points ``near``, expressed in
    the frame of ``pose``."""
    distance = cKDTree(near).query(scene, distance_upper_bound=radius_m)[0]
    return _posed(scene[distance < radius_m], np.linalg.inv(pose))


def pose_mismatch_cm(example: StageExample, pose: np.ndarray, mode: str, radius_m: float) -> float:
    """How far the scene around the gripper at ``pose`` is from the scene around it at the
    demonstration, in centimetres: the chamfer distance between the two neighbourhoods,
    each in the gripper's frame.

    Comparing what the gripper meets, not the poses, makes every pose that meets the scene
    as the demonstration did cost nothing, whatever the symmetry behind it: a bottle turned
    about its own axis on a flat plate, a mug swung about the peg it hangs on, a grasp
    elsewhere on the same rim. Pick: the scene points within ``radius_m`` of the gripper
    origin. Place: those within ``radius_m`` of the held object (the grasp cloud, posed). A
    pose that meets nothing where the demonstration met something costs ``radius_m``.
    """
    demo = np.asarray(example.pose, dtype=np.float64)
    scene = example.scene.xyz.astype(np.float64)

    def met(T: np.ndarray) -> np.ndarray:
        if mode == "place":
            near = _posed(example.grasp.xyz.astype(np.float64), T)
        else:
            near = T[None, :3, 3]
        return _local_scene(scene, T, near, radius_m)

    return 100 * _chamfer_m(met(demo), met(pose), radius_m)


def demo_fit_cm(
    model: EDFModel,
    examples: Sequence[StageExample],
    sampler: SamplerConfig,
    reach_box: tuple | None = None,
    radius_m: float = 0.02,
    seed: int = 0,
) -> list[float]:
    """For each demonstration: the :func:`pose_mismatch_cm` of the best pose the policy
    samples on its scene (and grasp cloud), with the given schedule and reachable box."""
    mode = model.config.mode
    policy = EDFPolicy({mode: model}, sampler, reach_box=reach_box)
    fits = []
    for example in examples:
        try:
            best = policy.infer(mode, example.scene, example.grasp, seed=seed).poses[0]
        except PolicyError as error:
            message = f"restarts: cannot sample a demonstration's scene: {error}"
            raise ValueError(message) from error
        fits.append(pose_mismatch_cm(example, best, mode, radius_m))
    return fits


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_json_atomic(data: dict, path: Path) -> None:
    with atomic_open(path) as stream:
        json.dump(data, stream, indent=1)


def _run_fit(run_dir: Path, stage: str, examples, config: TrainConfig) -> dict:
    """The run's fit, from ``fit.json`` when it was computed for this very checkpoint."""
    checkpoint = run_dir / f"{stage}.pt"
    restarts = config.restarts
    demonstrations = hashlib.sha256()
    for example in examples:
        demonstrations.update(np.asarray(example.pose, dtype=np.float64).tobytes())
        demonstrations.update(example.scene.xyz.tobytes())
    key = {
        "checkpoint_sha256": _file_digest(checkpoint),
        "restarts": config_to_dict(restarts),
        "demonstrations_sha256": demonstrations.hexdigest(),
    }
    cache = run_dir / "fit.json"
    if cache.exists():
        try:
            saved = json.loads(cache.read_text())
            if saved.get("format_version") == FIT_FORMAT_VERSION and saved.get("key") == key:
                return saved
        except (OSError, ValueError):
            pass  # unreadable: computed again below
    reach = (restarts.reach_min, restarts.reach_max) if restarts.reach_min else None
    model = load_checkpoint(checkpoint)
    pick = model.config.mode == "pick"
    radius_cm = restarts.pick_radius_cm if pick else restarts.place_radius_cm
    with deterministic_algorithms():
        fits = demo_fit_cm(
            model,
            examples,
            load_sampler_config(restarts.sampler),
            reach_box=reach,
            radius_m=radius_cm / 100,
        )
    result = {
        "format_version": FIT_FORMAT_VERSION,
        "key": key,
        "seed": config.seed,
        "fit_cm": [round(f, 4) for f in fits],
        "median_cm": float(np.median(fits)),
        "mean_cm": float(np.mean(fits)),
    }
    _write_json_atomic(result, cache)
    return result


def train_best_of(
    make_model: Callable[[], EDFModel],
    examples: Sequence[StageExample],
    config: TrainConfig,
    out_dir: str | os.PathLike,
    stage: str,
    train: Callable[..., list[dict]],
    progress: bool = True,
) -> tuple[list[dict], dict]:
    """Train ``config.restarts.count`` runs of a stage, keep the best-fitting one.

    Args:
        make_model: builds a fresh model; called after ``torch.manual_seed(run seed)``.
        examples: the stage's demonstrations.
        config: the training configuration (its ``seed`` is the first run's).
        out_dir: the checkpoint folder; runs go to ``<out_dir>/<stage>_restarts/``.
        stage: 'pick' or 'place'.
        train: ``train(model, examples, run_config, run_dir, stage, progress=...,
            label=...)``, i.e. :func:`edf_ros.training.train_stage` with its other
            arguments bound.
        progress: progress bars.

    Returns:
        The chosen run's log records and the selection summary (also written to
        ``<out_dir>/<stage>_restarts.json``). Every run resumes from its own state, and
        a finished run's fit is read back from its ``fit.json``, so an interrupted
        selection continues where it stopped.
    """
    out_dir = Path(out_dir)
    runs_dir = out_dir / f"{stage}_restarts"
    runs, logs = [], {}
    for offset in range(config.restarts.count):
        run_config = dataclasses.replace(config, seed=config.seed + offset)
        run_dir = runs_dir / f"seed{run_config.seed}"
        torch.manual_seed(run_config.seed)
        logs[run_config.seed] = train(
            make_model(), examples, run_config, run_dir, stage, progress=progress,
            label=f"{stage} (seed {run_config.seed}, run {offset + 1} of {config.restarts.count})",
        )  # fmt: skip
        runs.append(_run_fit(run_dir, stage, examples, run_config))
    chosen = min(runs, key=lambda run: (run["median_cm"], run["mean_cm"]))
    chosen_dir = runs_dir / f"seed{chosen['seed']}"
    for suffix in (".pt", "_log.jsonl", "_curve.png"):
        source, target = chosen_dir / f"{stage}{suffix}", out_dir / f"{stage}{suffix}"
        if source.exists():
            with source.open("rb") as original, atomic_open(target, "wb") as copy:
                shutil.copyfileobj(original, copy)
    save_config(config, out_dir / f"{stage}_train.yaml")
    summary = {
        "format_version": FIT_FORMAT_VERSION,
        "criterion": "median over the demonstrations of pose_mismatch_cm of the best "
        "sampled pose: how far the scene it meets is from the scene the demonstration "
        "meets (edf_ros.training.selection)",
        "chosen_seed": chosen["seed"],
        "runs": [{k: run[k] for k in ("seed", "median_cm", "mean_cm", "fit_cm")} for run in runs],
    }
    _write_json_atomic(summary, out_dir / f"{stage}_restarts.json")
    plot_restarts(summary, out_dir / f"{stage}_restarts.png", stage)
    return logs[chosen["seed"]], summary


def plot_restarts(summary: dict, png_path: Path, title: str) -> None:
    """Each run's fit on every demonstration (dots) and its median (bar), the kept run
    in colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = summary["runs"]
    figure, axis = plt.subplots(figsize=(max(3.6, 1.2 + 0.9 * len(runs)), 3.2))
    for index, run in enumerate(runs):
        kept = run["seed"] == summary["chosen_seed"]
        axis.bar(index, run["median_cm"], color="tab:green" if kept else "lightgrey")
        axis.plot([index] * len(run["fit_cm"]), run["fit_cm"], "k.", ms=4)
    axis.set_xticks(range(len(runs)), [f"seed {run['seed']}" for run in runs])
    if max(max(run["fit_cm"]) for run in runs) > 5.0:  # a few far misses: keep the rest legible
        axis.set_yscale("symlog", linthresh=1.0)
    axis.set_ylim(bottom=0.0)
    axis.set(ylabel="scene met: best pose vs demo, cm", title=f"{title}: restarts (green: kept)")
    figure.tight_layout()
    figure.savefig(png_path, dpi=100)
    plt.close(figure)
