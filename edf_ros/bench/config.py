"""What ``edf bench`` measures and how often (``config/bench.yaml``: ``quick`` and ``full``)."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["BenchConfig", "ScalingSteps"]

PAPER_MODES = ("measured", "extrapolated")


@dataclass(frozen=True)
class ScalingSteps:
    """Sampler steps of the scaling runs (the default schedule, shortened so that 10k
    samples fit the time budget; the growth with size does not depend on the step count)."""

    mh_steps: int = 20
    """Metropolis-Hastings steps."""
    langevin_steps: int = 10
    """Langevin steps."""
    refine_steps: int = 6
    """Refinement steps."""

    def __post_init__(self) -> None:
        if min(self.mh_steps, self.langevin_steps, self.refine_steps) < 0:
            raise ValueError("scaling steps must be >= 0")


@dataclass(frozen=True)
class BenchConfig:
    """Sizes and repeats of one benchmark run."""

    repeats: int = 5
    """Timed end-to-end pick and place inferences per configuration (after one warm-up)."""
    perception_repeats: int = 15
    """Timed PointCloud2 decode + crop + downsample runs per raw size."""
    scene_sizes: list[int] = field(default_factory=lambda: [5000, 20000, 100000, 500000])
    """Raw scene sizes (points before cropping and voxels) of the scaling runs."""
    sample_counts: list[int] = field(default_factory=lambda: [100, 1000, 10000])
    """Numbers of pose samples (sampler chains) of the scaling runs."""
    scaling_repeats: int = 2
    """Timed runs per scaling point."""
    scaling_steps: ScalingSteps = field(default_factory=ScalingSteps)
    """Sampler steps of the scaling runs."""
    paper_schedule: str = "measured"
    """'measured': run the paper's schedule; 'extrapolated': per-step costs of the default
    runs times the paper's step counts (quick runs; labelled as such in the report)."""
    paper_repeats: int = 2
    """Timed runs of each paper configuration when measured."""
    paper_model: bool = True
    """Build and time the paper's model size (its e3nn modules take tens of seconds to
    build on 2 cores, so quick runs skip it)."""
    paper_encoder_layers: int = 6
    """Encoder layers of the paper's model size (Ryu et al. 2023: 6; config/model.yaml: 2)."""
    train_demos: int = 3
    """Scripted demonstrations the training timing runs on."""
    train_iterations: int = 4
    """Training iterations timed per stage (the first is a warm-up, not counted)."""
    ros_calls: int = 8
    """SamplePoses calls per stage through infer_node (0: skip the ROS measurements)."""
    ros_raw_points: int = 20000
    """Raw scene points sent inside each SamplePoses request."""
    ros_sampler: str = "default"
    """infer_node's schedule: a section of config/sampling.yaml, or 'tiny' (a few steps)."""

    def __post_init__(self) -> None:
        if min(self.repeats, self.perception_repeats, self.scaling_repeats) < 1:
            raise ValueError("repeats must be >= 1")
        if self.paper_schedule not in PAPER_MODES:
            raise ValueError(f"paper_schedule must be one of {PAPER_MODES}")
        if self.paper_repeats < 1 or self.paper_encoder_layers < 1:
            raise ValueError("paper_repeats and paper_encoder_layers must be >= 1")
        if not self.scene_sizes or not self.sample_counts or min(self.scene_sizes) < 100:
            raise ValueError("scene_sizes (>= 100 points each) and sample_counts must be given")
        if min(self.sample_counts) < 1:
            raise ValueError("sample_counts must be >= 1")
        if self.train_demos < 1 or self.train_iterations < 2:
            raise ValueError("train_demos must be >= 1 and train_iterations >= 2")
        if self.ros_calls < 0 or self.ros_raw_points < 100:
            raise ValueError("ros_calls must be >= 0 and ros_raw_points >= 100")
