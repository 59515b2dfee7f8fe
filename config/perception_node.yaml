# perception_node parameters (edf_ros.perception.PerceptionConfig documents each field).
perception_node:
  ros__parameters:
    input_qos: sensor_data          # sensor_data | reliable | latched
    planning_frame: world           # scene clouds must arrive in it (or scene_transform applies)
    gripper_frame: gripper          # grasp clouds must arrive in it (or grasp_transform applies)
    scene_transform:                # a static transform for scene clouds in another frame
      source_frame: ""              # "" = none
      translation: [0.0, 0.0, 0.0]
      rotation_xyzw: [0.0, 0.0, 0.0, 1.0]
    grasp_transform:
      source_frame: ""
      translation: [0.0, 0.0, 0.0]
      rotation_xyzw: [0.0, 0.0, 0.0, 1.0]
    workspace_min: [-0.3, -0.3, -0.01]
    workspace_max: [0.3, 0.3, 0.35]
    grasp_box_min: [-0.15, -0.15, -0.15]
    grasp_box_max: [0.15, 0.15, 0.15]
    scene_voxel_size_m: 0.004       # fine: the model voxelizes again (scene_grids, model.yaml)
    grasp_voxel_size_m: 0.014       # the model's (config/model.yaml)
    max_points: 3000000             # larger raw clouds are refused
    min_points: 20
