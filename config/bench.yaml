# `edf bench` sizes and repeats (edf_ros.bench.BenchConfig documents every field).
# `quick` is the CI smoke run (under two minutes on 2 cores); `full` the one the README quotes.

quick:
  repeats: 2
  perception_repeats: 5
  scene_sizes: [5000, 20000, 100000]
  sample_counts: [100, 1000]
  scaling_repeats: 1
  scaling_steps: {mh_steps: 5, langevin_steps: 3, refine_steps: 2}
  paper_schedule: extrapolated  # per-step costs of the default runs times the paper's steps
  paper_repeats: 1
  paper_model: false            # its 6-layer encoders take ~25 s to build here
  train_demos: 2
  train_iterations: 2
  ros_calls: 2
  ros_raw_points: 20000
  ros_sampler: tiny             # the overhead does not depend on the schedule

full:
  repeats: 5
  perception_repeats: 15
  scene_sizes: [5000, 20000, 100000, 500000]
  sample_counts: [100, 1000, 10000]
  scaling_repeats: 2
  scaling_steps: {mh_steps: 20, langevin_steps: 20, refine_steps: 20}  # = default
  paper_schedule: measured
  paper_repeats: 2
  paper_model: true
  train_demos: 3
  train_iterations: 4
  ros_calls: 5
  ros_raw_points: 20000
  ros_sampler: default
