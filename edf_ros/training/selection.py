"""Training a stage several times and keeping the run that fits its demonstrations best.

From ten demonstrations the place models' success swings widely with the training seed
(bottle, the same recipe: 43 and 16 of 60 places), and a run that fails in the simulator
already fails on its own demonstrations: the sampler's best pose lands far from the
demonstrated one. So ``restarts.count`` runs are trained with seeds ``seed``,
``seed + 1``, ..., each is sampled on every training scene with the inference schedule,
and the run whose best poses land nearest the demonstrated ones (median over the
demonstrations of :func:`demo_fit_cm`) is kept. The runs live in
``<out>/<stage>_restarts/seed<N>/``; the chosen one's checkpoint, log and curve are copied
to ``<out>/<stage>.pt`` etc., and ``<out>/<stage>_restarts.json`` records every run's fit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from edf_ros.config import config_to_dict, save_config
from edf_ros.model import EDFModel, load_checkpoint
from edf_ros.policy import EDFPolicy, PolicyError, load_sampler_config
from edf_ros.sampling import SamplerConfig
from edf_ros.training.config import TrainConfig
from edf_ros.training.data import StageExample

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


def pose_mismatch_cm(
    example: StageExample, pose: np.ndarray, mode: str, pick_radius_m: float
) -> float:
    """How far ``pose`` lands from the demonstrated pose, in centimetres, up to the
    symmetries of what it acts on.

    Place: the chamfer distance between the grasp cloud (held object and gripper) posed at
    ``pose`` and at the demonstration, so a bottle turned about its own axis costs nothing.
    Pick: the chamfer distance between the scene points within ``pick_radius_m`` of the
    gripper origin, in the gripper's frame, at the two poses, so a grasp elsewhere on the
    same rim costs nothing; a grasp of empty space costs ``pick_radius_m``.
    """
    demo = np.asarray(example.pose, dtype=np.float64)
    if mode == "place":
        grasp = example.grasp.xyz.astype(np.float64)
        return 100 * _chamfer_m(_posed(grasp, demo), _posed(grasp, pose), pick_radius_m)
    scene = example.scene.xyz.astype(np.float64)

    def local(T: np.ndarray) -> np.ndarray:
        near = scene[np.linalg.norm(scene - T[:3, 3], axis=1) < pick_radius_m]
        return _posed(near, np.linalg.inv(T))

    return 100 * _chamfer_m(local(demo), local(pose), pick_radius_m)


def demo_fit_cm(
    model: EDFModel,
    examples: Sequence[StageExample],
    sampler: SamplerConfig,
    reach_box: tuple | None = None,
    pick_radius_m: float = 0.05,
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
        fits.append(pose_mismatch_cm(example, best, mode, pick_radius_m))
    return fits


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_json_atomic(data: dict, path: Path) -> None:
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(handle, "w") as stream:
        json.dump(data, stream, indent=1)
    os.replace(temporary, path)


def _copy_atomic(source: Path, target: Path) -> None:
    handle, temporary = tempfile.mkstemp(dir=target.parent, prefix=target.name, suffix=".tmp")
    os.close(handle)
    shutil.copyfile(source, temporary)
    os.replace(temporary, target)


def _run_fit(run_dir: Path, stage: str, examples, config: TrainConfig) -> dict:
    """The run's fit, from ``fit.json`` when it was computed for this very checkpoint."""
    checkpoint = run_dir / f"{stage}.pt"
    restarts = config.restarts
    key = {
        "checkpoint_sha256": _file_digest(checkpoint),
        "restarts": config_to_dict(restarts),
        "demonstrations": len(examples),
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
    fits = demo_fit_cm(
        load_checkpoint(checkpoint),
        examples,
        load_sampler_config(restarts.sampler),
        reach_box=reach,
        pick_radius_m=restarts.pick_radius_cm / 100,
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
        train: ``train(model, examples, run_config, run_dir, stage, progress=...)``, i.e.
            :func:`edf_ros.training.train_stage` with its other arguments bound.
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
            make_model(), examples, run_config, run_dir, stage, progress=progress
        )
        runs.append(_run_fit(run_dir, stage, examples, run_config))
    chosen = min(runs, key=lambda run: (run["median_cm"], run["mean_cm"]))
    chosen_dir = runs_dir / f"seed{chosen['seed']}"
    for suffix in (".pt", "_log.jsonl", "_curve.png"):
        source = chosen_dir / f"{stage}{suffix}"
        if source.exists():
            _copy_atomic(source, out_dir / f"{stage}{suffix}")
    save_config(config, out_dir / f"{stage}_train.yaml")
    summary = {
        "format_version": FIT_FORMAT_VERSION,
        "criterion": "median over the demonstrations of pose_mismatch_cm of the best "
        "sampled pose (edf_ros.training.selection)",
        "chosen_seed": chosen["seed"],
        "runs": [{k: run[k] for k in ("seed", "median_cm", "mean_cm", "fit_cm")} for run in runs],
    }
    _write_json_atomic(summary, out_dir / f"{stage}_restarts.json")
    return logs[chosen["seed"]], summary
