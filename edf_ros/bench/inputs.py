"""What the benchmark runs on: a simulated scene and grasp, clouds of given sizes, models."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

from edf_ros.config import load_config
from edf_ros.geometry import PointCloud
from edf_ros.model import EDFConfig, EDFModel, load_checkpoint, load_model_config
from edf_ros.paths import config_path, models_dir
from edf_ros.policy import STAGES

__all__ = ["models_for", "paper_model_config", "resample_surface", "simulated_observation"]


def simulated_observation(
    task: str = "mug", seed: int = 0, sim_profile: str = "default"
) -> tuple[PointCloud, PointCloud, dict]:
    """A real simulated scene (``full`` scenario) and the grasp cloud after an expert pick.

    Returns:
        (scene cloud, world frame; grasp cloud, gripper frame; a description of both).
    """
    from edf_ros.sim import Episode, SimConfig

    config = load_config(SimConfig, config_path("sim.yaml"), sim_profile)
    with Episode(task, "full", seed, config) as episode:
        scene = episode.observe_scene()
        pick = episode.expert_pick_pose("rim", np.random.default_rng([seed, 17]))
        picked = pick is not None and bool(episode.execute_pick(pick))
        grasp = episode.observe_grasp()
    about = {
        "task": task,
        "scenario": "full",
        "seed": seed,
        "sim_profile": sim_profile,
        "scene_points": len(scene),
        "scene_voxel_m": config.cameras.voxel_size_m,
        "grasp_points": len(grasp),
        "grasp_holds_object": picked,
    }
    return scene, grasp, about


def resample_surface(cloud: PointCloud, num_points: int, spacing_m: float, seed: int = 0):
    """``cloud`` with exactly ``num_points`` points on the same surfaces.

    Fewer points: a random subset. More: new points on segments between a point and one
    of its nearest neighbours closer than ``3 * spacing_m`` (the sim cloud's voxel), so
    they stay on the surface (a table stays a plane) as a denser camera would see it.
    """
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    if num_points <= len(cloud):
        return cloud.subset(np.sort(rng.choice(len(cloud), num_points, replace=False)))
    _, neighbours = cKDTree(cloud.xyz).query(cloud.xyz, k=7, distance_upper_bound=3 * spacing_m)
    neighbours = np.where(
        neighbours[:, 1:] < len(cloud), neighbours[:, 1:], np.arange(len(cloud))[:, None]
    )
    source = rng.integers(0, len(cloud), num_points - len(cloud))
    target = neighbours[source, rng.integers(0, neighbours.shape[1], len(source))]
    t = rng.uniform(0, 1, (len(source), 1)).astype(np.float32)
    xyz = cloud.xyz[source] + t * (cloud.xyz[target] - cloud.xyz[source])
    rgb = np.where(t < 0.5, cloud.rgb[source], cloud.rgb[target])
    return PointCloud(
        np.concatenate([cloud.xyz, xyz]).astype(np.float32),
        np.concatenate([cloud.rgb, rgb]).astype(np.float32),
        cloud.frame_id,
    )


def paper_model_config(config: EDFConfig, encoder_layers: int) -> EDFConfig:
    """``config`` at the paper's encoder depth (every other size as configured)."""
    return dataclasses.replace(
        config,
        scene_encoder=dataclasses.replace(config.scene_encoder, num_layers=encoder_layers),
        grasp_encoder=dataclasses.replace(config.grasp_encoder, num_layers=encoder_layers),
    )


def models_for(
    task: str, encoder_layers: int | None = None, seed: int = 0
) -> tuple[dict[str, EDFModel], str]:
    """Pick and place models: the shipped ``models/<task>/`` checkpoints when present
    (and no other depth is asked for), else random weights from config/model.yaml.

    Timings do not depend on the weights, only on the sizes.
    """
    shipped = models_dir() / task
    if encoder_layers is None and all((shipped / f"{s}.pt").exists() for s in STAGES):
        return {s: load_checkpoint(shipped / f"{s}.pt") for s in STAGES}, str(shipped)
    models = {}
    for stage in STAGES:
        config = load_model_config(config_path("model.yaml"), stage)
        if encoder_layers is not None:
            config = paper_model_config(config, encoder_layers)
        torch.manual_seed(seed)
        models[stage] = EDFModel(config).eval()
    depth = f", {encoder_layers} encoder layers" if encoder_layers else ""
    return models, f"random weights, config/model.yaml{depth}"


def parameter_count(model: torch.nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def checkpoint_folder(models: dict[str, EDFModel], folder: Path) -> Path:
    """Save ``models`` as pick.pt / place.pt in ``folder`` (for infer_node)."""
    from edf_ros.model import save_checkpoint

    folder.mkdir(parents=True, exist_ok=True)
    for stage, model in models.items():
        save_checkpoint(model, folder / f"{stage}.pt")
    return folder
