iterations: 150
demos_per_iteration: 1
learning_rate: 0.01
estimator: contrastive
temperature: 1.0
demo_energy_weight: 0.05
contact_weight_loss: 5.0
contact_scale_cm: 1.0
negatives:
  num_near: 128
  num_far: 96
  near_rotation_std_rad:
  - 0.3
  - 0.8
  - 2.0
  near_translation_std_m:
  - 0.015
  - 0.04
  - 0.1
  far_margin_m: 0.05
  num_model: 64
  model_sampler: train_negatives
  model_aligned_starts: false
mcmc_sampler: train_mcmc
mcmc_energy_l2: 0.0
mcmc_persistent: false
mcmc_restart_fraction: 0.05
point_jitter_voxels: 0.1
colour_jitter: 0.03
voxel_resampling: true
views:
  probability: 0.0
  cameras:
  - 1
  - 3
  radius_m: 0.15
  distance_m: 0.6
  min_elevation_deg: 0.0
  hpr_exponent: 2.5
weight_average_decay: 0.0
restarts:
  count: 2
  sampler: default
  reach_min:
  - -0.5
  - -0.5
  - -0.01
  reach_max:
  - 0.5
  - 0.5
  - 0.9
  pick_radius_cm: 5.0
  place_radius_cm: 2.0
checkpoint_every: 25
seed: 0
