"""Training one EDF stage model (pick or place) from a handful of demonstrations.

The default estimator is contrastive maximum likelihood: for each demo, the
energy of the demonstrated pose competes in a softmax against negatives drawn
from a fixed proposal (multi-scale perturbations of the demo, plus uniform
poses over the scene). This estimates the same gradient as the paper's
-grad E(demo) + E_model[grad E], with the model expectation replaced by a
self-normalized sum over proposal samples; no MCMC runs inside the loop, which
is what takes the reference code hours. The paper's estimator (negatives from
short-run MCMC chains of the current model) stays available as
``estimator: mcmc``, with persistent chains (``mcmc_persistent``) and a penalty
on the energies' scale (``mcmc_energy_l2``); config/train.yaml's ``pick_mcmc``
notes what it measured against the default.

Outputs in ``out_dir``: ``<stage>.pt`` (checkpoint with config and hash),
``<stage>_state.pt`` (resumable optimizer state), ``<stage>_log.jsonl`` (one
line per iteration), ``<stage>_curve.png`` and ``<stage>_train.yaml``.
A run killed mid-way resumes from its last saved state when started again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from edf_ros.atomic import atomic_open
from edf_ros.config import config_to_dict, save_config
from edf_ros.geometry import random_transform, so3_exp, transform_from_rt
from edf_ros.model import EDFModel, GraspEncoding, SceneEncoding, save_checkpoint
from edf_ros.policy import load_sampler_config, sampling_starts
from edf_ros.sampling import SamplerConfig, pose_box, sample_poses
from edf_ros.training.config import NegativeConfig, TrainConfig
from edf_ros.training.data import StageExample, augment_cloud, occlude_from_random_views

__all__ = ["deterministic_algorithms", "far_negatives", "near_negatives", "train_stage"]

STATE_FORMAT_VERSION = 1


def near_negatives(pose: torch.Tensor, config: NegativeConfig, generator: torch.Generator):
    """``(num_near, 4, 4)`` perturbations of ``pose (4, 4)``, each at one random noise scale."""
    n = config.num_near
    scales = torch.randint(len(config.near_rotation_std_rad), (n,), generator=generator)
    rotation_std = torch.tensor(config.near_rotation_std_rad, dtype=pose.dtype)[scales, None]
    translation_std = torch.tensor(config.near_translation_std_m, dtype=pose.dtype)[scales, None]
    omega = torch.randn(n, 3, generator=generator, dtype=pose.dtype) * rotation_std
    offset = torch.randn(n, 3, generator=generator, dtype=pose.dtype) * translation_std
    return transform_from_rt(pose[:3, :3] @ so3_exp(omega), pose[:3, 3] + offset)


def far_negatives(box, config: NegativeConfig, generator: torch.Generator, dtype):
    """``(num_far, 4, 4)`` poses, Haar rotation, translation uniform over ``box`` (low, high):
    the box inference samples in (:func:`edf_ros.sampling.pose_box`)."""
    low, high = (torch.as_tensor(corner, dtype=dtype) for corner in box)
    return random_transform(config.num_far, low, high, generator, dtype)


@contextlib.contextmanager
def deterministic_algorithms():
    """Torch's deterministic kernels inside the block; the caller's setting after it.

    On more than one thread, the gradient of indexing with repeated indices (``x[idx]``,
    as in the neighbour gathers) is summed in the order the threads finish, so two runs
    of one recipe parted in the loss's sixth decimal at the third step (bottle place,
    2 threads) and then went apart. With the deterministic kernels they repeat; on one
    thread the bits are the same either way. ``warn_only``: an op without a deterministic
    kernel warns instead of stopping a training."""
    enabled = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(enabled, warn_only=warn_only)


def _atomic_torch_save(obj, path: Path) -> None:
    with atomic_open(path, "wb") as stream:
        torch.save(obj, stream)


class _StageRun:
    def __init__(self, model, examples, config, out_dir, stage, mcmc_sampler, negative_sampler):
        self.model, self.examples, self.config = model, list(examples), config
        self.out_dir, self.stage, self.mcmc_sampler = Path(out_dir), stage, mcmc_sampler
        self.negative_sampler = negative_sampler
        # persistent MCMC chains (config.mcmc_persistent): final poses per example index
        self.chains: dict[int, torch.Tensor] = {}
        self.optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
        # the moving average of the weights (config.weight_average_decay), by parameter name
        self.average = (
            {name: p.detach().clone() for name, p in model.named_parameters()}
            if config.weight_average_decay
            else None
        )
        self.paths = {
            kind: self.out_dir / name
            for kind, name in {
                "checkpoint": f"{stage}.pt",
                "state": f"{stage}_state.pt",
                "log": f"{stage}_log.jsonl",
                "curve": f"{stage}_curve.png",
                "config": f"{stage}_train.yaml",
            }.items()
        }

    # ---------------------------------------------------------------- state

    def resume(self) -> int:
        path = self.paths["state"]
        if not path.exists():
            return 0
        state = torch.load(path, map_location="cpu", weights_only=True)
        if state.get("format_version") != STATE_FORMAT_VERSION:
            raise ValueError(f"{path}: unknown training-state format")
        if state["train_config"] != config_to_dict(self.config):
            raise ValueError(
                f"{path}: saved with another training config; delete it or use a new --out"
            )
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        if self.average is not None:
            self.average = {name: value.clone() for name, value in state["average"].items()}
        self.chains = {int(key): value for key, value in state.get("chains", {}).items()}
        self._truncate_log(state["iteration"])
        return int(state["iteration"])

    def _truncate_log(self, iterations_done: int) -> None:
        log = self.paths["log"]
        if log.exists():
            lines = log.read_text().splitlines()[:iterations_done]
            log.write_text("".join(line + "\n" for line in lines))

    def _update_average(self) -> None:
        if self.average is None:
            return
        with torch.no_grad():
            for name, p in self.model.named_parameters():
                self.average[name].lerp_(p, 1 - self.config.weight_average_decay)

    def _set_parameters(self, values: dict[str, torch.Tensor]) -> None:
        with torch.no_grad():
            for name, p in self.model.named_parameters():
                p.copy_(values[name])

    def _save_weights(self, iteration: int) -> None:
        metadata = {"iteration": iteration}
        if self.average is None:
            save_checkpoint(self.model, self.paths["checkpoint"], metadata=metadata)
            return
        # the checkpoint gets the averaged weights; training goes on from the iterate
        iterate = {name: p.detach().clone() for name, p in self.model.named_parameters()}
        self._set_parameters(self.average)
        try:
            metadata["weight_average_decay"] = self.config.weight_average_decay
            save_checkpoint(self.model, self.paths["checkpoint"], metadata=metadata)
        finally:
            self._set_parameters(iterate)

    def save(self, iteration: int) -> None:
        self._save_weights(iteration)
        state = {
            "format_version": STATE_FORMAT_VERSION,
            "iteration": iteration,
            "train_config": config_to_dict(self.config),
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
        }
        if self.average is not None:
            state["average"] = self.average
        if self.chains:
            state["chains"] = {str(key): value for key, value in self.chains.items()}
        _atomic_torch_save(state, self.paths["state"])
        plot_curve(self.paths["log"], self.paths["curve"], self.stage)

    # ---------------------------------------------------------------- one step

    def _encode(self, example: StageExample, rng: np.random.Generator):
        cfg, model = self.config, self.model
        scene = example.scene
        if cfg.views.probability and rng.random() < cfg.views.probability:
            scene = occlude_from_random_views(scene, example.pose[:3, 3], cfg.views, rng)
        scene = augment_cloud(
            scene,
            model.config.scene_voxel_size_m,
            rng,
            cfg.point_jitter_voxels,
            cfg.colour_jitter,
            cfg.voxel_resampling,
        )
        scene_encoding = model.encode_scene_points(scene.xyz, scene.rgb)
        if model.config.mode == "pick":
            return scene, scene_encoding, model.encode_grasp_points(None)
        grasp = augment_cloud(
            example.grasp,
            model.config.grasp_voxel_size_m,
            rng,
            cfg.point_jitter_voxels,
            cfg.colour_jitter,
            cfg.voxel_resampling,
        )
        return scene, scene_encoding, model.encode_grasp_points(grasp.xyz, grasp.rgb)

    def _loss(self, index, rng, generator):
        cfg, model, example = self.config, self.model, self.examples[index]
        scene, scene_encoding, grasp_encoding = self._encode(example, rng)
        demo = torch.as_tensor(example.pose, dtype=model.dtype)
        grasp_xyz = example.grasp.xyz if model.config.mode == "place" else None
        box = pose_box(scene.xyz, cfg.negatives.far_margin_m, grasp_xyz)
        if cfg.estimator == "contrastive":
            parts = [
                near_negatives(demo, cfg.negatives, generator),
                far_negatives(box, cfg.negatives, generator, model.dtype),
            ]
            if cfg.negatives.num_model:
                parts.append(
                    self._model_negatives(
                        box, scene_encoding, grasp_encoding, generator, self.negative_sampler
                    )
                )
            negatives = torch.cat(parts)
        else:
            initial = self._persistent_starts(index, box, generator, model.dtype)
            negatives = self._model_negatives(
                box, scene_encoding, grasp_encoding, generator, self.mcmc_sampler, initial
            )
            if cfg.mcmc_persistent:
                self.chains[index] = negatives
        energies = model.energy(torch.cat((demo[None], negatives)), scene_encoding, grasp_encoding)
        if cfg.estimator == "contrastive":
            logits = -energies / cfg.temperature
            loss = -torch.log_softmax(logits, dim=0)[0] + cfg.demo_energy_weight * energies[0]
        else:
            loss = energies[0] - energies[1:].mean()
            if cfg.mcmc_energy_l2:
                scale = energies[0] ** 2 + energies[1:].square().mean()
                loss = loss + cfg.mcmc_energy_l2 * scale
        kl = None
        if cfg.contact_weight_loss and model.config.mode == "place":
            kl = self._contact_divergence(scene, grasp_encoding, demo)
            loss = loss + cfg.contact_weight_loss * kl
            kl = kl.item()
        rank = (energies[1:] < energies[0]).double().mean().item()
        return loss, energies[0].item(), energies[1:].mean().item(), rank, kl

    def _contact_divergence(self, scene, grasp_encoding, demo) -> torch.Tensor:
        """KL(target || query weights), the target a softmax of minus each query point's
        distance to the scene at the demonstration (``contact_scale_cm``)."""
        posed = grasp_encoding.query_points_m.detach() @ demo[:3, :3].T + demo[:3, 3]
        scene_xyz = torch.as_tensor(scene.xyz, dtype=posed.dtype)
        gap_cm = torch.cdist(posed, scene_xyz).min(1).values * 100
        target = torch.softmax(-gap_cm / self.config.contact_scale_cm, 0)
        weights = grasp_encoding.weights
        return (target * (target.clamp_min(1e-12).log() - weights.clamp_min(1e-12).log())).sum()

    def _persistent_starts(self, index, box, generator, dtype):
        """This example's chains from its last step, a share restarted (None: start afresh)."""
        chains = self.chains.get(index) if self.config.mcmc_persistent else None
        if chains is None:
            return None
        restart = torch.rand(len(chains), generator=generator) < self.config.mcmc_restart_fraction
        chains = chains.clone()
        low, high = (torch.as_tensor(corner, dtype=dtype) for corner in box)
        chains[restart] = random_transform(int(restart.sum()), low, high, generator, dtype)
        return chains

    def _model_negatives(
        self, box, scene_encoding, grasp_encoding, generator, sampler, initial_poses=None
    ):
        """Final states of chains on the current model (no gradient to it): short runs, or
        continued from ``initial_poses`` (persistent chains). Fresh chains start as the
        policy's do (:func:`~edf_ros.policy.sampling_starts`), the model's start pool only
        with ``negatives.model_aligned_starts``."""
        frozen_scene = SceneEncoding(key=scene_encoding.key.detached())
        frozen_grasp = GraspEncoding(
            grasp_encoding.query_points_cm.detach(),
            grasp_encoding.descriptors.detach(),
            grasp_encoding.weights.detach(),
        )

        def energy(poses):
            return self.model.energy(poses, frozen_scene, frozen_grasp)

        low, high = box
        pool = pairs = None
        if initial_poses is None:
            pool, pairs = sampling_starts(
                self.model, frozen_scene, frozen_grasp, sampler, generator,
                pool=self.config.negatives.model_aligned_starts,
            )  # fmt: skip
        place = self.model.config.mode == "place"
        result = sample_poses(
            energy,
            sampler,
            tuple(low),
            tuple(high),
            generator,
            anchor_points=frozen_scene.points_m,
            start_pool=pool,
            anchor_body_points=frozen_grasp.query_points_m if place else None,
            initial_poses=initial_poses,
            anchor_pairs=pairs,
        )
        return result.chain_poses.detach()

    # ---------------------------------------------------------------- loop

    def run(self, progress: bool, label: str | None = None) -> list[dict]:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        save_config(self.config, self.paths["config"])
        start_iteration = self.resume()
        cfg = self.config
        schedule = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer,
            lambda i: (
                0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(i, cfg.iterations) / cfg.iterations))
            ),
            last_epoch=start_iteration - 1 if start_iteration else -1,
        )
        bar = tqdm(
            range(start_iteration, cfg.iterations),
            initial=start_iteration,
            total=cfg.iterations,
            desc=f"train {label or self.stage}",
            disable=not progress,
            unit="it",
        )
        with self.paths["log"].open("a") as log:
            for iteration in bar:
                record = self._step(iteration)
                record["lr"] = schedule.get_last_lr()[0]
                schedule.step()
                log.write(json.dumps(record) + "\n")
                log.flush()
                bar.set_postfix(loss=f"{record['loss']:.3f}", rank=f"{record['demo_rank']:.3f}")
                if (iteration + 1) % cfg.checkpoint_every == 0 or iteration + 1 == cfg.iterations:
                    self.save(iteration + 1)
        if start_iteration >= cfg.iterations:
            plot_curve(self.paths["log"], self.paths["curve"], self.stage)
        if self.average is not None:  # end holding what the checkpoint holds
            self._set_parameters(self.average)
        return [json.loads(line) for line in self.paths["log"].read_text().splitlines()]

    def _step(self, iteration: int) -> dict:
        cfg = self.config
        rng = np.random.default_rng([cfg.seed, iteration])
        generator = torch.Generator().manual_seed(cfg.seed * 1_000_003 + iteration)
        start = time.perf_counter()
        chosen = rng.choice(
            len(self.examples), min(cfg.demos_per_iteration, len(self.examples)), replace=False
        )
        self.optimizer.zero_grad()
        totals, divergences = np.zeros(4), []
        for index in chosen:
            loss, demo_energy, negative_energy, rank, kl = self._loss(int(index), rng, generator)
            (loss / len(chosen)).backward()
            totals += (loss.item(), demo_energy, negative_energy, rank)
            if kl is not None:
                divergences.append(kl)
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), 10.0)
        self.optimizer.step()
        self._update_average()
        loss, demo_energy, negative_energy, rank = totals / len(chosen)
        record = {
            "iteration": iteration + 1,
            "loss": loss,
            "demo_energy": demo_energy,
            "negative_energy": negative_energy,
            "demo_rank": rank,
        }
        if divergences:  # contact_weight_loss: how far the query weights are from contact
            record["contact_kl"] = float(np.mean(divergences))
        record["seconds"] = time.perf_counter() - start
        return record


def plot_curve(log_path: Path, png_path: Path, title: str) -> None:
    """Loss and demo rank against iteration, from the JSON-lines log."""
    if not log_path.exists():
        return
    records = [json.loads(line) for line in log_path.read_text().splitlines() if line]
    if not records:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    iterations = [r["iteration"] for r in records]
    figure, (loss_axis, rank_axis) = plt.subplots(1, 2, figsize=(9, 3.2))
    loss_axis.plot(iterations, [r["loss"] for r in records], lw=1)
    loss_axis.set(xlabel="iteration", ylabel="loss", title=f"{title}: loss")
    rank_axis.plot(iterations, [r["demo_rank"] for r in records], lw=1)
    top = max(0.05, max(r["demo_rank"] for r in records))
    rank_axis.set(xlabel="iteration", ylabel="negatives below the demo", ylim=(0, top))
    rank_axis.set_title(f"{title}: demo rank")
    figure.tight_layout()
    figure.savefig(png_path, dpi=100)
    plt.close(figure)


def train_stage(
    model: EDFModel,
    examples: Sequence[StageExample],
    config: TrainConfig,
    out_dir: str | os.PathLike,
    stage: str,
    mcmc_sampler: SamplerConfig | None = None,
    progress: bool = True,
    negative_sampler: SamplerConfig | None = None,
    label: str | None = None,
) -> list[dict]:
    """Train ``model`` in place on ``examples``; resumes from ``out_dir`` if a state is there.

    Runs on torch's deterministic kernels (:func:`deterministic_algorithms`), so a recipe
    trained again with the same seed and thread count gives the same weights.

    With ``config.weight_average_decay`` the model ends holding the averaged weights, as
    the checkpoint does (the training state keeps the iterate, to resume from).

    Args:
        model: a fresh (or resumed) EDF model of the stage's mode.
        examples: demonstrations of this stage (``grasp`` set for place).
        config: the training configuration.
        out_dir: folder for checkpoint, state, log, curve and config dump.
        stage: 'pick' or 'place' (file names).
        mcmc_sampler: short-run schedule for ``estimator: mcmc``.
        progress: show a progress bar.
        negative_sampler: schedule of the model-sample negatives of the contrastive
            estimator (default: the ``negatives.model_sampler`` section of config/sampling.yaml).
        label: the progress bar's name (default: ``stage``).

    Returns:
        The per-iteration log records of the whole run.
    """
    if not examples:
        raise ValueError("no demonstrations to train on")
    if model.config.mode == "place" and any(e.grasp is None or e.grasp.is_empty for e in examples):
        raise ValueError("place training needs a non-empty grasp cloud in every example")
    if config.estimator == "mcmc" and mcmc_sampler is None:
        raise ValueError("estimator 'mcmc' needs a sampler config (mcmc_sampler)")
    if (
        config.estimator == "contrastive"
        and config.negatives.num_model
        and negative_sampler is None
    ):
        negative_sampler = load_sampler_config(config.negatives.model_sampler)
    if negative_sampler is not None and negative_sampler.num_chains != config.negatives.num_model:
        negative_sampler = dataclasses.replace(
            negative_sampler, num_chains=config.negatives.num_model
        )
    run = _StageRun(model, examples, config, out_dir, stage, mcmc_sampler, negative_sampler)
    with deterministic_algorithms():
        return run.run(progress, label)
