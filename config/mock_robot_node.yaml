# mock_robot_node parameters (edf_ros.sim.robot.MockRobotConfig).
mock_robot_node:
  ros__parameters:
    task: mug
    scenario: full            # upright | pose | instance | distractor | full
    seed: 0                   # first episode; ~/reset moves to the next
    sim_profile: default      # section of config/sim.yaml
    image_dir: ""             # set to save a camera image after every step
    planning_frame: world
    input: target             # target: execute <stage>_target poses; candidates: the best
                              # feasible pose of the ranked <stage>_candidates (PoseArray)
    replans: 2                # candidates: where the planner accepts none, sample again
                              # (fresh seed, latest clouds) up to this many times, as edf eval
    sample_service: /infer_node/sample_poses   # the SamplePoses service asked to sample again
