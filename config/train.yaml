# Training (edf_ros.training.TrainConfig; every field is documented there), per stage.
# `edf train` reads the section named after the stage.

pick:
  iterations: 200
  demos_per_iteration: 2
  learning_rate: 0.003
  estimator: contrastive        # or `mcmc`: the paper's estimator (slow)
  temperature: 1.0
  negatives:
    num_near: 192
    num_far: 64
    near_rotation_std_rad: [0.05, 0.2, 0.6, 1.5]
    near_translation_std_m: [0.004, 0.012, 0.03, 0.08]
    far_margin_m: 0.05
  mcmc_sampler: train_mcmc
  point_jitter_voxels: 0.1      # paper: 0.1 voxel
  colour_jitter: 0.03           # paper: 0.03
  voxel_resampling: true
  checkpoint_every: 50
  seed: 0

place:
  iterations: 200
  demos_per_iteration: 2
  learning_rate: 0.003
  estimator: contrastive
  temperature: 1.0
  negatives:
    num_near: 192
    num_far: 64
    near_rotation_std_rad: [0.05, 0.2, 0.6, 1.5]
    near_translation_std_m: [0.004, 0.012, 0.03, 0.08]
    far_margin_m: 0.05
  mcmc_sampler: train_mcmc
  point_jitter_voxels: 0.1
  colour_jitter: 0.03
  voxel_resampling: true
  checkpoint_every: 50
  seed: 0
