"""infer_node's candidate markers: the gripper outline of edf_ros.visualization, per pose."""

import numpy as np
from std_msgs.msg import Header
from visualization_msgs.msg import Marker

from edf_ros.ros.markers import candidate_markers
from edf_ros.visualization import GRIPPER_SEGMENTS_M


def test_one_gripper_marker_per_pose_best_thick_and_green():
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, :3, 3] = [[0.1, 0, 0.2], [0.2, 0, 0.2], [0.3, 0, 0.2]]
    markers = candidate_markers(poses, np.array([1.0, 3.0, 2.0]), Header(frame_id="world"), "pick")
    clear, *grippers = markers.markers
    assert clear.action == Marker.DELETEALL and len(grippers) == 3
    assert [m.id for m in grippers] == [0, 1, 2]
    outline = [(p.x, p.y, p.z) for p in grippers[0].points]
    np.testing.assert_allclose(outline, GRIPPER_SEGMENTS_M.reshape(-1, 3))
    assert grippers[0].scale.x > grippers[1].scale.x
    assert (grippers[0].color.g, grippers[0].color.r) == (1.0, 0.0)  # lowest energy
    assert (grippers[1].color.g, grippers[1].color.r) == (0.0, 1.0)  # highest
    assert grippers[2].pose.position.x == 0.3 and grippers[2].header.frame_id == "world"
