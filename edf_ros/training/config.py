"""Training configuration. Defaults live in config/train.yaml."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["NegativeConfig", "Restarts", "TrainConfig", "ViewAugmentation"]

ESTIMATORS = ("contrastive", "mcmc")


@dataclass(frozen=True)
class NegativeConfig:
    """Where the contrastive estimator draws its negative poses."""

    num_near: int = 192
    """Negatives near the demonstrated pose (multi-scale Gaussian perturbations)."""
    num_far: int = 64
    """Negatives uniform over the sampling box (see ``far_margin_m``) and SO(3)."""
    near_rotation_std_rad: tuple[float, ...] = (0.05, 0.2, 0.6, 1.5)
    """Rotation noise scales; each near negative takes one at random."""
    near_translation_std_m: tuple[float, ...] = (0.004, 0.012, 0.03, 0.08)
    """Translation noise scales, paired with the rotation scales above."""
    far_margin_m: float = 0.05
    """Margin added around the scene's bounding box (for place, plus the grasp cloud's
    reach, as at inference: :func:`edf_ros.sampling.pose_box`) for far and model
    negatives."""
    num_model: int = 32
    """Negatives sampled from the current model (short-run chains of ``model_sampler``):
    they find the spurious low-energy poses that fixed proposals never visit."""
    model_sampler: str = "train_negatives"
    """Section of config/sampling.yaml for the model-sample negatives."""
    model_aligned_starts: bool = False
    """Start the model-sample chains as inference does: from the model's
    descriptor-aligned poses as well as the anchored random ones (``init_candidates``
    of each), so the spurious minima that inference starts from are pushed up."""

    def __post_init__(self) -> None:
        if min(self.num_near, self.num_far, self.num_model) < 0:
            raise ValueError("negative counts must be >= 0")
        if self.num_near + self.num_far + self.num_model == 0:
            raise ValueError("need at least one negative (num_near + num_far > 0)")
        if len(self.near_rotation_std_rad) != len(self.near_translation_std_m):
            raise ValueError("near_rotation_std_rad and near_translation_std_m must pair up")
        if (
            not self.near_rotation_std_rad
            or min(self.near_rotation_std_rad + self.near_translation_std_m) <= 0
        ):
            raise ValueError("noise scales must be positive and non-empty")


@dataclass(frozen=True)
class ViewAugmentation:
    """Re-observe the demonstration's neighbourhood from random cameras
    (:func:`edf_ros.training.data.occlude_from_random_views`)."""

    probability: float = 0.0
    """Chance, per example and iteration, of the re-observation (0: off)."""
    cameras: tuple[int, int] = (1, 3)
    """Fewest and most random viewpoints; a point stays if any of them sees it."""
    radius_m: float = 0.15
    """Neighbourhood of the demonstrated gripper position that is re-observed."""
    distance_m: float = 0.6
    """Camera distance from the demonstrated gripper position."""
    min_elevation_deg: float = 0.0
    """Lowest camera elevation above the demonstration's horizon. Negative reaches below
    it: the scene cameras, 60 deg above the table, sit between -30 and +30 deg of a lying
    object's own horizon."""
    hpr_exponent: float = 2.5
    """Hidden point removal's flipping radius, 10**exponent times the farthest distance."""

    def __post_init__(self) -> None:
        if not 0 <= self.probability <= 1:
            raise ValueError(f"views.probability must be in [0, 1], got {self.probability}")
        if len(self.cameras) != 2 or not 1 <= self.cameras[0] <= self.cameras[1]:
            raise ValueError(f"views.cameras must be [min, max], 1 <= min <= max: {self.cameras}")
        if min(self.radius_m, self.distance_m) <= 0 or not -90 <= self.min_elevation_deg < 90:
            raise ValueError("views: radius_m, distance_m > 0 and min_elevation_deg in [-90, 90)")


@dataclass(frozen=True)
class Restarts:
    """Several training runs of a stage, the best-fitting one kept
    (:mod:`edf_ros.training.selection`)."""

    count: int = 1
    """Runs, with seeds ``seed``, ``seed + 1``, ...; 1: a single run, no selection."""
    sampler: str = "default"
    """Section of config/sampling.yaml that samples each run on its training scenes."""
    reach_min: tuple[float, ...] = ()
    """Lower corner of the reachable box for the gripper origin while sampling, planning
    frame, metres, as the inference node's ``reach_min``; empty: no limit. Without it a
    place chain may settle under the table (a flat surface looks the same from below)."""
    reach_max: tuple[float, ...] = ()
    """Upper corner of that box."""
    pick_radius_cm: float = 5.0
    """Pick fit: the scene points within this of the gripper origin are compared."""
    place_radius_cm: float = 2.0
    """Place fit: the scene points within this of the held object are compared."""

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f"restarts.count must be >= 1, got {self.count}")
        if len(self.reach_min) != len(self.reach_max) or len(self.reach_min) not in (0, 3):
            raise ValueError("restarts.reach_min and reach_max: both [x, y, z] or both []")
        if any(lo > hi for lo, hi in zip(self.reach_min, self.reach_max, strict=True)):
            raise ValueError("restarts.reach_min must not exceed reach_max")
        if not min(self.pick_radius_cm, self.place_radius_cm) > 0:
            raise ValueError("restarts.pick_radius_cm and place_radius_cm must be > 0")


@dataclass(frozen=True)
class TrainConfig:
    """How one stage model (pick or place) is trained from demonstrations."""

    iterations: int = 200
    """Optimizer steps."""
    demos_per_iteration: int = 2
    """Demonstrations whose losses are averaged in one step."""
    learning_rate: float = 3e-3
    """Adam learning rate (cosine-decayed to 10% over the run)."""
    estimator: str = "contrastive"
    """'contrastive': softmax over the demo and proposal negatives (maximum likelihood with a
    sampled partition function); 'mcmc': the paper's E(demo) - mean E(MCMC samples)."""
    temperature: float = 1.0
    """Energies are divided by this in the contrastive softmax."""
    demo_energy_weight: float = 0.0
    """Contrastive only: add this times E(demo) to the loss. The softmax alone is served as
    well by inflating every energy (descriptor norms grow, the demo well narrows to a
    spike no sampler finds) as by matching descriptors at the demo; this asks for a
    match."""
    contact_weight_loss: float = 0.0
    """Place: add this times KL(target || query weights), the target putting weight on
    the query points that touch the scene at the demonstration (softmax of minus their
    distance to the nearest scene point over ``contact_scale_cm``), so the energy is
    carried by the contact (a bottle's base, a mug's handle) rather than spread over
    points that sit in free space."""
    contact_scale_cm: float = 1.0
    """Distance scale of that target, centimetres."""
    negatives: NegativeConfig = field(default_factory=NegativeConfig)
    """Negative poses of the contrastive estimator."""
    mcmc_sampler: str = "train_mcmc"
    """Section of config/sampling.yaml for the MCMC estimator's short-run chains."""
    mcmc_energy_l2: float = 0.0
    """MCMC only: add this times (E(demo)^2 + mean E(negatives)^2) to the loss. The MCMC
    loss E(demo) - mean E(negatives) is unbounded below: without a check on the energies'
    scale it can grow them without end (Du and Mordatch, 2019, regularise the same way)."""
    mcmc_persistent: bool = False
    """MCMC only: keep each demonstration's chains from one step to the next and continue
    them (persistent contrastive divergence) instead of starting short runs afresh."""
    mcmc_restart_fraction: float = 0.05
    """Persistent chains only: the share of chains restarted uniformly over the box at each
    step, so that the chains keep exploring instead of settling in one mode for good."""
    point_jitter_voxels: float = 0.1
    """Gaussian jitter of every point, in units of the stage's voxel size (paper: 0.1)."""
    colour_jitter: float = 0.03
    """Gaussian jitter of colours, clipped to [0, 1] (paper: 0.03)."""
    voxel_resampling: bool = True
    """Shift the voxel grid by a random offset before downsampling, per iteration."""
    views: ViewAugmentation = field(default_factory=ViewAugmentation)
    """Re-observation of the demonstration's neighbourhood from random cameras."""
    weight_average_decay: float = 0.0
    """0: the checkpoint holds the last iterate. d in (0, 1): it holds an exponential moving
    average of the weights, updated after every step with decay d (Polyak averaging; the
    mean over roughly the last 1 / (1 - d) steps). One demonstration per step makes each
    step's gradient noisy, and the last iterate is one draw from that noise."""
    restarts: Restarts = field(default_factory=Restarts)
    """Train several runs and keep the one whose best sampled poses meet the training
    scenes most as the demonstrations did."""
    checkpoint_every: int = 50
    """Save the weights and the resumable training state every this many iterations."""
    seed: int = 0
    """Seeds every random draw (per iteration, so a resumed run continues identically)."""

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.demos_per_iteration < 1 or self.checkpoint_every < 1:
            raise ValueError("iterations, demos_per_iteration, checkpoint_every must be >= 1")
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if not self.learning_rate > 0 or not self.temperature > 0:
            raise ValueError("learning_rate and temperature must be > 0")
        if not 0 <= self.weight_average_decay < 1:
            raise ValueError(
                f"weight_average_decay must be in [0, 1), got {self.weight_average_decay!r}"
            )
        if self.point_jitter_voxels < 0 or self.colour_jitter < 0:
            raise ValueError("jitter scales must be >= 0")
        if not self.contact_weight_loss >= 0 or not self.contact_scale_cm > 0:
            raise ValueError("contact_weight_loss must be >= 0 and contact_scale_cm > 0")
        if not self.demo_energy_weight >= 0:
            raise ValueError(f"demo_energy_weight must be >= 0, got {self.demo_energy_weight!r}")
        if self.estimator != "mcmc" and (self.mcmc_persistent or self.mcmc_energy_l2):
            raise ValueError("mcmc_persistent and mcmc_energy_l2 apply to estimator 'mcmc' only")
        if not self.mcmc_energy_l2 >= 0:
            raise ValueError(f"mcmc_energy_l2 must be >= 0, got {self.mcmc_energy_l2!r}")
        if not 0 <= self.mcmc_restart_fraction <= 1:
            raise ValueError(
                f"mcmc_restart_fraction must be in [0, 1], got {self.mcmc_restart_fraction!r}"
            )
        if not math.isfinite(self.learning_rate):
            raise ValueError("learning_rate must be finite")
