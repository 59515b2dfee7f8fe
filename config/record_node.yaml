# record_node parameters (edf_ros.demonstrations.RecorderConfig), for your own demonstrations.
record_node:
  ros__parameters:
    task: mug                 # name written into each record: `edf train --task mug`
    out_dir: data/demos/recorded   # demo_<task>_<NNNNNN>.npz, never overwritten
    max_gap_m: 0.05           # frame checks before writing (see check_demonstration)
    input_qos: sensor_data    # clouds: sensor_data | reliable | latched
    pose_qos: reliable        # gripper_pose
    max_message_age_s: 2.0    # refuse a capture whose latest message is older (a source that
                              # stopped); 0: no limit (latched, one-shot publishers)
    perception:               # frames, crop boxes, voxels of the recorded clouds
      planning_frame: world
      gripper_frame: gripper
      workspace_min: [-0.3, -0.3, -0.01]
      workspace_max: [0.3, 0.3, 0.35]
      grasp_box_min: [-0.15, -0.15, -0.15]
      grasp_box_max: [0.15, 0.15, 0.15]
      scene_voxel_size_m: 0.004   # fine: training voxelizes again on shifted grids
      grasp_voxel_size_m: 0.004
      max_points: 3000000
      min_points: 20
