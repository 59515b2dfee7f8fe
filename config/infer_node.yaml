# infer_node parameters (edf_ros.inference.InferenceConfig and PerceptionConfig).
infer_node:
  ros__parameters:
    task: mug                 # loads models/<task>/ when checkpoint_dir is empty
    checkpoint_dir: ""
    sampler: default          # section of config/sampling.yaml (default | fast | paper)
    sampling_file: ""
    num_samples: 0            # poses returned when a request asks for 0; 0: all found
    continuous: false         # true: sample on every processed scene/grasp cloud, publish targets
    continuous_settle_s: 0.1  # continuous: a scene and a grasp cloud within this make one place
    max_pending: 4            # requests queued behind the running one; more get 'busy'
    torch_threads: 0          # 0: one per available core, less one (see InferenceConfig)
    reach_min: [-0.5, -0.5, -0.01]   # the robot's reachable box for the gripper origin
    reach_max: [0.5, 0.5, 0.9]       # (the mock robot's); [] and [] for no limit
    # the gripper's body, kept above the reach box's floor at place (x, y, z per point,
    # gripper frame): the mock robot's palm corners and fingers (edf_ros.sim.gripper.body_points)
    gripper_points_m: [0.015, 0.05, -0.05,  0.015, 0.05, -0.07,  0.015, -0.05, -0.05,
                       0.015, -0.05, -0.07,  -0.015, 0.05, -0.05,  -0.015, 0.05, -0.07,
                       -0.015, -0.05, -0.05,  -0.015, -0.05, -0.07,  0.0, 0.05, 0.0,
                       0.0, 0.05, -0.05,  0.0, -0.05, 0.0,  0.0, -0.05, -0.05]
    perception:               # how clouds sent inside service requests are processed
      planning_frame: world
      gripper_frame: gripper
      workspace_min: [-0.3, -0.3, -0.01]
      workspace_max: [0.3, 0.3, 0.35]
      grasp_box_min: [-0.15, -0.15, -0.15]
      grasp_box_max: [0.15, 0.15, 0.15]
      scene_voxel_size_m: 0.004     # fine: the model voxelizes again (scene_grids, model.yaml)
      grasp_voxel_size_m: 0.014
      max_points: 3000000
      min_points: 20
