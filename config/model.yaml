# EDF energy models (edf_ros.model.EDFConfig), one section per task stage (and variant).
# Radii are centimetres (the model works in cm); voxel sizes are metres.
pick: &pick
  mode: pick
  temperature: 0.1      # energy = distance / 0.1: sharp from the start (see EDFConfig)
  use_colour: false     # geometry only: object colours vary by instance (see EDFConfig)
  # gripper frame, cm: between the fingertips, beside them (where the wall goes), up the
  # fingers and at the palm (where free space must be); positions are then learned
  pick_query_points_cm: [[0, 0, 0], [0, 0, -4], [0, 0, -8], [0, 2, -2], [0, -2, -2]]
  descriptor_init_std: 0.1
  descriptor_irreps: "10x0e+10x1o+4x2e+2x3o"
  scene_voxel_size_m: 0.017
  grasp_voxel_size_m: 0.014
  scene_encoder:
    irreps_hidden: "10x0e+10x1o+5x2e+3x3o"
    lmax: 3
    radius_cm: 4.0
    num_layers: 2
    num_basis: 10
    radial_hidden: 32
    num_neighbors: 15.0
  key_field:
    radius_cm: 2.5
    directional_channels: 2
    cell_fraction: 0.5

# The pick reading the scene on three shifted voxel grids (EDFConfig.scene_grids; inference
# only, the same weights as `pick`). Bottle picks, `full`, validation seeds 300000-300079,
# the pick executed and judged with no place (2026-12-18, session 26): 60 of 80 against 48
# with one grid (14 gained, 2 lost), two grids 56. It costs two more scene encodings: the
# pick took 2.5-2.8 times as long (alternated calls, slow host). With session 27's
# convolution kernel `edf bench` reads 0.47 s on a quiet hour and 0.65 s on a busier one
# (target 0.5 s). Shipped for the bottle.
pick_grids:
  <<: *pick
  scene_grids: 3

place: &place
  mode: place
  temperature: 0.1
  use_colour: false
  query_selection: farthest_points   # spread over the grasp cloud (see EDFConfig)
  num_query_points: 24
  aligned_queries: 24   # sampling starts try every query point on the scene's points
  descriptor_irreps: "10x0e+10x1o+4x2e+2x3o"
  scene_voxel_size_m: 0.017
  grasp_voxel_size_m: 0.014
  scene_encoder:
    irreps_hidden: "10x0e+10x1o+5x2e+3x3o"
    lmax: 3
    radius_cm: 4.0
    num_layers: 2
    num_basis: 10
    radial_hidden: 32
    num_neighbors: 15.0
  key_field: &place_key_field
    radius_cm: 5.0
    directional_channels: 2
    cell_fraction: 0.5
  grasp_encoder:
    irreps_hidden: "10x0e+10x1o+5x2e+3x3o"
    lmax: 3
    radius_cm: 4.0
    num_layers: 2
    num_basis: 10
    radial_hidden: 32
    num_neighbors: 15.0
  query_field:
    radius_cm: 2.5
    directional_channels: 2
    cell_fraction: 0.5

# Place for the plate tasks (bowl, bottle): the plate is a thin disc on a flat table,
# nearly invisible to geometry alone, so colour is used (bowl place, 10 held-out trials:
# 5/10 with colour, 2/10 without). `edf train --model-section place=place_colour`.
place_colour: &place_colour
  <<: *place
  use_colour: true

# Place on the hanger's peg (the mug): the key field read at 3 cm instead of 5. The peg
# must thread the handle's hole, which leaves 3-9 mm round a 1 cm peg, and the shipped
# r = 5 model set the hole 0.6-2.0 cm off the peg's axis in 16 of 20 failures (0.1-1.3
# cm in its successes); its energy was lower there than with the hole on the axis, so
# the offset is the model's, not the sampler's. Mug `full`, 100 trials, models/mug's
# pick: seeds 100000+ 0.72 against 0.59, fresh seeds 200000+ 0.66 against 0.58, and
# faster (fewer neighbours per query point). Run to run the spread is wide: place after
# the same picks, seeds 100000-100039, r = 5: 19/39 and 22/39 (150 and 300 iterations),
# r = 3: 34/39 (the shipped seed 0), 21/39 (seed 1), 24/39 (300 iterations); r = 2.5:
# 21/39, r = 2: 7/39 (a patchy field between 1.7 cm voxels). The plates keep 5 cm: with
# 3, bowl 26/39 against 31/39, bottle 4/20 against 5/20 (same seeds).
# `edf train --model-section place=place_peg`.
place_peg: &place_peg
  <<: *place
  key_field:
    <<: *place_key_field
    radius_cm: 3.0

# The type-0-only ablation (the paper's NDF-like baseline, Table III): each section above
# with 74 type-0 descriptor channels (the dimension of 10x0e+10x1o+4x2e+2x3o) and nothing
# else changed, so differences come from the descriptor types alone (no type-1 part: no
# rotation can be read from a descriptor, so sampling starts are surface-anchored only).
# `edf train --model-section pick=pick_type0 --model-section place=place_type0`.
pick_type0:
  <<: *pick
  descriptor_irreps: "74x0e"

place_type0:
  <<: *place
  descriptor_irreps: "74x0e"

place_colour_type0:
  <<: *place_colour
  descriptor_irreps: "74x0e"

place_peg_type0:
  <<: *place_peg
  descriptor_irreps: "74x0e"
