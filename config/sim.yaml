# Simulated world settings (edf_ros.sim.config.SimConfig), one section per profile.
# Pick one with --profile; unknown keys are errors.

# What `edf demos` and `edf sim show` use by default.
default:
  cameras:
    scene_width: 320
    scene_height: 240
    grasp_width: 240
    grasp_height: 180
    voxel_size_m: 0.004

# The paper's cameras: 3 scene cameras at 480x360, 60 deg field of view.
paper:
  cameras:
    scene_width: 480
    scene_height: 360
    grasp_width: 320
    grasp_height: 240
    voxel_size_m: 0.004

# Tests and CI: small images, so a full episode renders in well under a second.
ci:
  cameras:
    scene_width: 160
    scene_height: 120
    grasp_width: 96
    grasp_height: 72
    voxel_size_m: 0.005
