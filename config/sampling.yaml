# SE(3) sampling schedules (edf_ros.sampling.SamplerConfig; every field is documented there).
# Select one by section name: `default` (used by the nodes and `edf infer`), `fast` or `paper`.

default: &default
  # Starts on descriptor-aligned and surface-anchored candidates land on the modes, so
  # the chains only explore locally: short MH with small proposals, short Langevin.
  num_chains: 50
  init_candidates: 1000        # chains start importance-resampled from candidates at points
  init_offset_std_m: 0.02
  matched_starts: true         # the model's candidates: best descriptor matches (see SamplerConfig)
  # place: the other 1,000 candidates put a query point on a scene point among the 256 best
  # rotation-free matches, at random rotations (SamplerConfig.matched_anchors): a plate is
  # flat, so no rotation can be read from its descriptors and the bottle stood upside down.
  # Place after expert picks, validation seeds 300000-300019, shipped models, against 0:
  # bottle (`upright`) 9/20 against 5/20, bowl (`full`) 20/20 against 16/20, mug (`full`)
  # 17/20 against 16/20
  matched_anchors: 256
  temperature: 1.0
  mh_steps: 20
  mh_rotation_std_rad: 0.3     # 17 deg
  mh_translation_std_m: 0.01
  resample: true               # sharpens toward the lowest-energy chains (p^2), for inference
  langevin_steps: 20
  langevin_rotation_dt: 0.001
  langevin_translation_dt: 1.0e-5
  langevin_max_rotation_step_rad: 0.2
  langevin_max_translation_step_m: 0.02
  # Half the Langevin and refinement steps (10 and 10) took the place 19%, 8% and 15%
  # less time (bottle, bowl, mug; alternated, 2 threads) but lost trials: `full`, 100
  # test trials, shipped models, mug 65 against 74 (12 gained, 21 lost), bowl 84 against
  # 86, bottle 20 against 21 (2026-12-17). So the default keeps 20 and 20.
  refine_steps: 20
  refine_rotation_lr: 0.02
  refine_translation_lr: 0.002
  merge_translation_m: 0.01
  merge_angle_rad: 0.262       # 15 deg
  # place: keep the held object's query points and the gripper's body above the reach
  # box's floor (energy + this x depth^2, cm; SamplerConfig.floor_weight). Without it the
  # bottle's best places stood it under the table or upside down through the plate, the
  # planner refused them, and the first it took lay 12-37 places down the list. Bottle
  # `full`, validation seeds 300000-300159: 78 of 160 against 70 (13 gained, 5 lost; the
  # same 108 picks); weight 0.3: 73, 3.0: 79. A first version (6 gripper points): bowl 58
  # of 60 either way, mug 42 against 43 of 60.
  floor_weight: 1.0

# `default`, with the candidate starts ranked on the 8 heaviest query points (place; the
# chains then run on all 24). Mug scene, place median 1.25 -> 1.11 s (ranking 0.32 ->
# 0.09 s); full scenario, 100 trials, same seeds: mug 0.54 against 0.59, bowl 0.79
# against 0.78, so not the default. Measured again on 2026-12-17 (session 16), every cell
# of Tables II-IV (100 test trials each, shipped models): the plates' place takes 0.76
# against 0.99 s (bottle, edf bench's scene, 2 threads), but the bottle succeeded in 136
# of its 500 trials against 168 (55 trials gained, 87 lost); bowl 465 against 456, mug
# 369 against 359. `edf eval --sampler fast`, infer_node's `sampler`.
fast:
  <<: *default
  start_query_points: 8

# The published EDF schedule (Ryu et al. 2023, appendix; ../shared/FACTS.md):
# 100 chains, 1,000 MH steps, 300 Langevin steps, 100 refinement steps.
paper:
  num_chains: 100
  temperature: 1.0
  mh_steps: 1000
  mh_rotation_std_rad: 0.785
  mh_translation_std_m: 0.05
  resample: true
  langevin_steps: 300
  langevin_rotation_dt: 0.001
  langevin_translation_dt: 1.0e-5
  langevin_max_rotation_step_rad: 0.2
  langevin_max_translation_step_m: 0.02
  refine_steps: 100
  refine_rotation_lr: 0.02
  refine_translation_lr: 0.002
  merge_translation_m: 0.01
  merge_angle_rad: 0.262
  floor_weight: 1.0            # not the paper's: the robot's floor, as in `default`

# Short-run chains for the MCMC training estimator (TrainConfig.estimator: mcmc).
train_mcmc:
  num_chains: 64
  temperature: 1.0
  mh_steps: 50
  mh_rotation_std_rad: 0.785
  mh_translation_std_m: 0.05
  resample: false
  langevin_steps: 20
  langevin_rotation_dt: 0.001
  langevin_translation_dt: 1.0e-5
  langevin_max_rotation_step_rad: 0.2
  langevin_max_translation_step_m: 0.02
  refine_steps: 0
  refine_rotation_lr: 0.02
  refine_translation_lr: 0.002
  merge_translation_m: 0.01
  merge_angle_rad: 0.262

# Persistent chains for the MCMC training estimator (TrainConfig.mcmc_persistent): each
# demonstration's chains go on from where its last step left them, so a few short, local
# steps per step suffice.
train_mcmc_persistent:
  num_chains: 64
  temperature: 1.0
  mh_steps: 20
  mh_rotation_std_rad: 0.3
  mh_translation_std_m: 0.02
  resample: false
  langevin_steps: 10
  langevin_rotation_dt: 0.001
  langevin_translation_dt: 1.0e-5
  langevin_max_rotation_step_rad: 0.2
  langevin_max_translation_step_m: 0.02
  refine_steps: 0
  refine_rotation_lr: 0.02
  refine_translation_lr: 0.002
  merge_translation_m: 0.01
  merge_angle_rad: 0.262

# Model-sample negatives of the contrastive training estimator (num_chains is set by
# train.yaml's negatives.num_model): short chains, cheap, on the current model.
train_negatives: &train_negatives
  num_chains: 32
  init_candidates: 1000        # surface-anchored starts: find the spurious minima on surfaces
  init_offset_std_m: 0.02
  temperature: 1.0
  mh_steps: 30
  mh_rotation_std_rad: 0.785
  mh_translation_std_m: 0.05
  resample: true
  langevin_steps: 10
  langevin_rotation_dt: 0.001
  langevin_translation_dt: 1.0e-5
  langevin_max_rotation_step_rad: 0.2
  langevin_max_translation_step_m: 0.02
  refine_steps: 10
  refine_rotation_lr: 0.02
  refine_translation_lr: 0.002
  merge_translation_m: 0.01
  merge_angle_rad: 0.262

# `train_negatives` with the place chains started as inference starts them: from the
# model's descriptor-matched poses (with `negatives.model_aligned_starts`) and with query
# points put on the best-matching scene points (`matched_anchors`), so the minima the
# policy's sampler finds are pushed up. Used by train.yaml's `place_matched` sections.
train_negatives_matched:
  <<: *train_negatives
  matched_starts: true
  matched_anchors: 256

# `default`, with the merged poses ranked by the mean energy of 32 poses drawn around each
# (3 mm, 0.05 rad): a wide well above a narrow spike. `full`, 100 trials, same seeds (the
# same chains; only the ranking differs): mug 0.73 against 0.72 (12 trials gained, 11
# lost), bowl 0.78 against 0.78 (9 and 9), so not the default. `--sampler basin`.
basin:
  <<: *default
  basin_samples: 32
  basin_rotation_std_rad: 0.05
  basin_translation_std_m: 0.003
