# Report of a pick or place executed by a robot (the PyBullet mock robot).

std_msgs/Header header

# 'pick' or 'place'.
string task

# True when the stage's success check passed.
bool success

# Why the stage failed ('' on success), e.g. 'unreachable', 'collision',
# 'dropped', 'wrong frame'.
string reason

# The gripper pose that was executed, in the planning frame.
geometry_msgs/PoseStamped pose
