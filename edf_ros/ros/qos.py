"""The QoS profiles the nodes use, by name (so parameters can choose them)."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

__all__ = ["LATCHED", "RELIABLE", "RESULTS", "qos_by_name"]

# Processed clouds and targets: a late joiner (RViz, a restarted node) gets the latest.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Execution results: the robot may report a stage before DDS discovery has matched a
# monitor that started earlier; transient-local delivers the last ten on the match.
RESULTS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def qos_by_name(name: str) -> QoSProfile:
    """'sensor_data' (best effort, camera drivers' default), 'reliable' or 'latched'."""
    profiles = {"sensor_data": qos_profile_sensor_data, "reliable": RELIABLE, "latched": LATCHED}
    if name not in profiles:
        raise ValueError(f"unknown QoS profile '{name}'; choose one of {sorted(profiles)}")
    return profiles[name]
