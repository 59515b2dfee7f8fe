"""Sampling schedules. Defaults live in config/sampling.yaml (fast default and the paper's)."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["SamplerConfig"]


@dataclass(frozen=True)
class SamplerConfig:
    """Schedule of the SE(3) sampler: Metropolis-Hastings, then Langevin, then refinement."""

    num_chains: int = 100
    """Chains run in parallel, started Haar-uniform in rotation, uniform in the box."""
    init_candidates: int = 0
    """0: chains start uniform (the paper). N > 0: draw N candidate poses (Haar rotation,
    origin at a random observed point plus ``init_offset_std_m`` noise), score them in one
    batch, and start the chains from ``num_chains`` of them drawn in proportion to
    exp(-E / temperature) (sampling-importance-resampling). A grasp's origin lies at a
    surface, so this spends the chains there instead of in empty space; it needs the
    cloud's points (``anchor_points``), else it falls back to uniform in the box."""
    init_offset_std_m: float = 0.02
    """Std of the Gaussian offset of a candidate's origin from its anchor point, metres."""
    matched_starts: bool = False
    """With ``init_candidates``: the model's descriptor-aligned candidates are its best
    single-point matches over every (observed point, heavy query point) pair
    (EDFModel.matched_poses), not alignments at observed points drawn at random. Place
    after an expert pick, held-out trials: the expert's pose scored below the sampler's
    best in 5 of 10 mug trials with random alignments, 1 of 39 with matched ones (bowl:
    7 of 12 against 3 of 12), so the sampler, not the model, lost those."""
    start_query_points: int = 0
    """With ``init_candidates``: rank the candidate starts with only this many of the
    grasp's query points, the heaviest (weights renormalised; 0: all). Ranking thousands of
    candidates at every query point is the place sampler's largest single cost, and the
    chains then run on the full energy."""
    anchor_query_points: bool = False
    """Each anchored candidate puts one of the caller's body points (drawn at random), not
    the pose's origin, at its anchor. Place passes the grasp's query points, since the held
    object is what touches the scene; pick passes none, so it always anchors the origin."""
    matched_anchors: int = 0
    """Place, with ``init_candidates``: the anchored candidates put a query point on a scene
    point chosen among the this-many pairs whose descriptors match best under any rotation
    (EDFModel.matched_pairs), with a Haar rotation, instead of the gripper origin on a
    random observed point (0). Covers the modes ``matched_starts`` cannot orient: on a flat
    patch (a plate) the type-1 key descriptors vanish and the aligned rotation is arbitrary."""
    temperature: float = 1.0
    """Target density exp(-E / temperature)."""
    mh_steps: int = 100
    """Metropolis-Hastings steps per chain (exploration)."""
    mh_rotation_std_rad: float = math.radians(45.0)
    """Std of the body-frame rotation-vector proposal, radians."""
    mh_translation_std_m: float = 0.05
    """Std of the body-frame Gaussian translation proposal, metres."""
    resample: bool = True
    """After MH, resample chains in proportion to exp(-E / temperature)."""
    langevin_steps: int = 50
    """Langevin steps per chain, on (quaternion, translation)."""
    langevin_rotation_dt: float = 1e-3
    """Langevin step size for the rotation (rad^2 per unit energy gradient)."""
    langevin_translation_dt: float = 1e-5
    """Langevin step size for the translation (m^2 per unit energy gradient)."""
    langevin_max_rotation_step_rad: float = 0.2
    """Clip each Langevin rotation step to this angle (the paper clips by gradient norm)."""
    langevin_max_translation_step_m: float = 0.02
    """Clip each Langevin translation step to this length."""
    refine_steps: int = 30
    """Noise-free Adam steps on the energy, from the Langevin samples."""
    refine_rotation_lr: float = 0.02
    """Adam learning rate for the rotation vector, radians."""
    refine_translation_lr: float = 0.002
    """Adam learning rate for the translation, metres."""
    merge_translation_m: float = 0.01
    """Poses closer than this in translation and ``merge_angle_rad`` in rotation are merged."""
    merge_angle_rad: float = math.radians(15.0)
    """Rotation threshold for merging near-duplicate poses."""
    basin_samples: int = 0
    """0: the merged poses are ranked by their own energy. N > 0: by the mean energy of N
    poses drawn around each (body-frame Gaussian noise of ``basin_rotation_std_rad`` and
    ``basin_translation_std_m``), so a wide well ranks above a narrow spike of the same
    depth: the wide one holds more of the distribution's mass."""
    basin_rotation_std_rad: float = 0.05
    """Rotation noise of the basin samples, radians."""
    basin_translation_std_m: float = 0.003
    """Translation noise of the basin samples, metres."""
    floor_weight: float = 0.0
    """Place, where a reach box is given: the energy rises by this times the squared depth
    (cm) below the box's floor of every query point of the held object and every point of
    the gripper's body (:class:`edf_ros.policy.EDFPolicy`'s ``gripper_points_m``), so the
    chains keep what the robot holds, and the robot itself, above the table. A cloud shows
    surfaces only: under the table is as empty as the air above it, and a plate seen from
    below looks as it does from above, so without it the lowest place energies stood the
    bottle under the table or upside down through the plate. 0: off."""

    def __post_init__(self) -> None:
        counts = (
            "num_chains",
            "init_candidates",
            "start_query_points",
            "matched_anchors",
            "mh_steps",
            "langevin_steps",
            "refine_steps",
            "basin_samples",
        )
        for name in counts:
            value = getattr(self, name)
            if not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
        if self.num_chains < 1:
            raise ValueError("num_chains must be at least 1")
        positive = (
            "temperature", "init_offset_std_m", "mh_rotation_std_rad", "mh_translation_std_m",
            "langevin_rotation_dt", "langevin_translation_dt", "langevin_max_rotation_step_rad",
            "langevin_max_translation_step_m", "refine_rotation_lr", "refine_translation_lr",
            "merge_translation_m", "merge_angle_rad", "basin_rotation_std_rad",
            "basin_translation_std_m",
        )  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.floor_weight >= 0:
            raise ValueError(f"floor_weight must be >= 0, got {self.floor_weight!r}")
