mode: pick
descriptor_irreps: 10x0e+10x1o+4x2e+2x3o
scene_voxel_size_m: 0.017
grasp_voxel_size_m: 0.014
grasp_grids: 1
scene_grids: 3
scene_encoder:
  irreps_hidden: 10x0e+10x1o+5x2e+3x3o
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
grasp_encoder:
  irreps_hidden: 10x0e+10x1o+5x2e+3x3o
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
num_query_points: 4
pick_query_points_cm:
- - 0.0
  - 0.0
  - 0.0
- - 0.0
  - 0.0
  - -4.0
- - 0.0
  - 0.0
  - -8.0
- - 0.0
  - 2.0
  - -2.0
- - 0.0
  - -2.0
  - -2.0
descriptor_init_std: 0.1
query_selection: attention
query_attention_scale: 1.0
aligned_queries: 1
use_colour: false
temperature: 0.1
