# Training (edf_ros.training.TrainConfig; every field is documented there), per stage.
# `edf train` reads the section named after the stage.

pick: &pick
  iterations: 150
  demos_per_iteration: 1
  learning_rate: 0.005
  estimator: contrastive        # or `mcmc`: the paper's estimator (see pick_mcmc below)
  temperature: 1.0
  negatives:
    num_near: 128
    num_far: 96
    # no finer scale: a 5 mm / 6 deg neighbour of a rim grasp is as good a grasp, and
    # pushing it up only adds noise to the gradient
    near_rotation_std_rad: [0.3, 0.8, 2.0]
    near_translation_std_m: [0.015, 0.04, 0.1]
    far_margin_m: 0.05
    num_model: 64               # short chains on the current model, started at observed points
    model_sampler: train_negatives
  mcmc_sampler: train_mcmc
  point_jitter_voxels: 0.1      # paper: 0.1 voxel
  colour_jitter: 0.03           # paper: 0.03
  voxel_resampling: true
  checkpoint_every: 25
  seed: 0

# Pick with the demonstration's neighbourhood re-observed from random cameras on 70% of
# the examples (TrainConfig.views): demonstrations show upright objects seen from above
# and all round, a test object lying on its side is seen from one side. Bottle `full`,
# 100 trials: pick 62/100 against 60/100, so not used by the shipped models.
# `edf train --train-section pick=pick_views`.
pick_views:
  <<: *pick
  views:
    probability: 0.7
    cameras: [1, 2]
    radius_m: 0.15
    distance_m: 0.6
    min_elevation_deg: -30.0
    hpr_exponent: 2.5

place: &place
  iterations: 150
  demos_per_iteration: 1
  learning_rate: 0.01          # mug place, 11 trials: 0.005 -> 0.2-0.27, 0.01 -> 6/11
  estimator: contrastive        # or `mcmc`: the paper's estimator (see pick_mcmc below)
  temperature: 1.0
  negatives: &place_negatives
    num_near: 128
    num_far: 96
    # no finer scale: a 5 mm / 6 deg neighbour of a rim grasp is as good a grasp, and
    # pushing it up only adds noise to the gradient
    near_rotation_std_rad: [0.3, 0.8, 2.0]
    near_translation_std_m: [0.015, 0.04, 0.1]
    far_margin_m: 0.05
    num_model: 64               # short chains on the current model, started at observed points
    model_sampler: train_negatives
  mcmc_sampler: train_mcmc
  point_jitter_voxels: 0.1      # paper: 0.1 voxel
  colour_jitter: 0.03           # paper: 0.03
  voxel_resampling: true
  checkpoint_every: 25
  seed: 0

# Place with the checkpoint holding the mean of about the last 20 iterates
# (TrainConfig.weight_average_decay). `full`, 100 trials, shipped picks, same seeds:
# mug 0.70 against 0.72, bowl 0.80 against 0.78, bottle 0.19 against 0.14; mug place after
# expert picks, validation seeds 300000-300039: 32 against 29 of 39 (seed 0), 24 against
# 22 (seed 1). Smaller than the spread between training seeds (29 and 22 for `place`),
# so not used by the shipped models. `edf train --train-section place=place_average`
# (place_plate_average for the plates).
place_average:
  <<: *place
  weight_average_decay: 0.95

# Place on a plate (bowl, bottle): also ask for a descriptor match at the demo (see
# TrainConfig.demo_energy_weight). Bowl place, 32 trials with expert picks: 0 -> 10/32,
# 0.05 -> 18/32; mug place, 31 trials: 0 -> 12/31, 0.05 -> 7/31, so the mug keeps `place`.
# Bottle place (`upright`, expert picks, validation seeds 300000-300039, 2026-12-17):
# 0 -> 1/40 and 2/40 (training seeds 0, 1), 0.03 -> 20, 0.05 -> 20, 18 and 11 (seeds 0,
# 0 again, 1), 0.1 -> 2, 0.2 -> 3 (seed 0): a narrow window.
# `edf train --train-section place=place_plate`.
# Trained twice (TrainConfig.restarts; the sections built on this one inherit it), keeping
# the run whose best sampled poses meet the training scenes as the demonstrations did.
# Bowl, training seeds 0-2 (2 threads), `instance`, validation seeds 300000-300059, expert
# picks: 53, 50 and 9 of 60 placed, fits 0.42, 0.38 and 2.02 cm (median). The bowl's and
# the bottle's shipped place models train with place_plate_contact below.
place_plate: &place_plate
  <<: *place
  demo_energy_weight: 0.05
  restarts:
    count: 2
    sampler: default
    # the mock robot's reach (infer_node.yaml), as at inference; its floor bounds the held
    # object as well (sampling.yaml's floor_weight), not the gripper, which training does
    # not know (the shipped fits were sampled before the floor, in session 21)
    reach_min: [-0.5, -0.5, -0.01]
    reach_max: [0.5, 0.5, 0.9]
    place_radius_cm: 2.0

place_plate_average:
  <<: *place_plate
  weight_average_decay: 0.95

# Place on a plate with the query weights pulled to the points that touch the scene at
# the demonstration (TrainConfig.contact_weight_loss). At the demonstration 20 of the
# bottle's 24 query points sit in free space, and with nearly even weights the body's
# points made any surface cheaper than the vacuum, so the placed bottles tilted and sank.
# Measured on 2026-12-18, place after expert picks, validation seeds (trained with 2
# threads):
# - bottle `upright`, seeds 300000-300059: training seed 0 placed 43 of 60 against 26 for
#   `place_plate` (23 trials gained, 6 lost), seed 1 16 against 8 (13 gained, 5 lost);
#   weight 1 placed 33 and weight 20 34 (seed 0);
# - bowl `instance`, seeds 300000-300059: 55 of 59 against 54 (single runs, no restarts);
#   mug (`place` with it, `place_peg` model): 52 of 76 against 58.
# - bowl again on 2026-12-18 (session 24), trained twice as below (2 threads): the kept run
#   (seed 0, fit 0.34 cm against 0.40) placed 115 of 120 (`instance`, seeds
#   300000-300119, expert picks) against 104 for the `place_plate` model it replaced (14
#   gained, 3 lost; 61 against 55 of its 65 wide bowls), and the other run 104 (12 gained,
#   12 lost). `full` with model picks (seeds 300000-300059): 56 of 60 against 50.
# - mug again on 2026-12-18 (session 25), trained twice as below but without the plates'
#   demo-energy term (`full`, seeds 300000-300079, expert picks): the kept run (seed 1,
#   fit 0.35 cm) hung 55 of 76 and seed 0 (0.36 cm) 42, against 58: the mug keeps `place`.
# The shipped bowl and bottle place models.
# `edf train --train-section place=place_plate_contact`.
# Trained twice, as place_plate (seeds 0 and 1, TrainConfig.restarts). Seven runs of this recipe
# (seeds 0-4, and 0-1 again: before session 23, 2-thread training did not repeat itself)
# placed 43, 16, 35, 45, 28, 41 and 20 of 60 bottles (`upright`, validation seeds
# 300000-300059, expert picks) and fitted their demonstrations 0.67, 1.01, 0.50, 0.84,
# 3.93, 0.48 and 0.87 cm (median). So the kept run of any two placed 37.3 of 60 on
# average, of any three 39.4, a single run 32.6.
# A third run (seed 2, session 25) fitted 0.65 cm (bottle, against 0.42 kept) and 0.39 (bowl,
# against 0.34): with three runs both would keep the models they ship, so the count stays 2.
# For the mug the fit did not follow success (0.39, 0.56 and 0.39 cm for 58, 51 and 48 of
# 76 hung, `full`, seeds 300000-300079), so the mug trains once.
place_plate_contact:
  <<: *place_plate
  contact_weight_loss: 5.0

# Place with the model-sample negatives started as inference starts (sampling.yaml
# `train_negatives_matched`). Measured on 2026-12-18 (session 20), after expert picks:
# - bottle (`place_plate_matched`), `upright`, validation seeds 300000-300059: 26 of 60
#   placed, as `place_plate` (26); trained 450 iterations 22, and 19 with the paper's
#   sampling schedule. At 450 iterations the demonstration scores below every pose the
#   sampler finds on 6 of its 10 training scenes (`place_plate`: 1 of 10): the model fits
#   better, but the default sampler misses the demonstration's mode there;
# - mug (`place_matched` with `place_peg`, 450 iterations), `full`, seeds
#   300000-300079: 37 of 76 against 58 of 76.
# So not used by the shipped models.
# `edf train --train-section place=place_matched` (place_plate_matched for the plates).
place_matched:
  <<: *place
  negatives: &matched_negatives
    <<: *place_negatives
    model_sampler: train_negatives_matched
    model_aligned_starts: true

place_plate_matched:
  <<: *place_plate
  negatives: *matched_negatives

# The paper's estimator: loss E(demo) - mean E(negatives), the negatives being the end
# states of 64 short MCMC chains on the current model (config/sampling.yaml `train_mcmc`:
# 50 MH and 20 Langevin steps per training step; the paper ran 10,000 and 3,000).
# Measured on the bowl, 2026-12-17, validation seeds (not the test seeds), `full`:
# - pick, seeds 300000-300119, the shipped place model after it: picked 116 of 120 and
#   placed 100, against 117 and 100 for `pick` (contrastive), so either does;
# - place after expert picks, seeds 300000-300039: 10 of 40 with mcmc_energy_l2 0.01 and
#   13 with 0.1, against 36 for `place_plate`; without the penalty the energies grew
#   without bound (3e7 after 150 steps), and the loss with them;
# - persistent chains (`pick_pcd`): picked 32 of 40 against 38 (seeds 300000-300039);
# - bottle pick (`full`, seeds 300000-300039, where picks among distractors fail): 24 of
#   40 (mcmc) and 25 (persistent) against 27;
# - seconds per step (median of 10, 2 threads, one after another): pick 0.57 (mcmc),
#   0.47 (persistent), 0.56 (contrastive); place 0.72 (mcmc), 0.77 (contrastive).
# So the shipped models train with the contrastive estimator.
# `edf train --train-section pick=pick_mcmc --train-section place=place_mcmc`.
pick_mcmc: &pick_mcmc
  <<: *pick
  estimator: mcmc

# Persistent chains (persistent contrastive divergence): each demonstration's chains go on
# from where its previous step left them (sampling.yaml `train_mcmc_persistent`: 20 MH and
# 10 Langevin steps per step), 5% of them restarted at random each time.
pick_pcd:
  <<: *pick_mcmc
  mcmc_sampler: train_mcmc_persistent
  mcmc_persistent: true
  mcmc_restart_fraction: 0.05

place_mcmc:
  <<: *place
  estimator: mcmc
  mcmc_energy_l2: 0.01   # keeps the energies' scale bounded (see TrainConfig.mcmc_energy_l2)
