"""The EDF model: equivariant encoders, key/query descriptor fields and the SE(3) energy.

Imports no ROS, no simulator. See :mod:`edf_ros.model._edf` for the design.
"""

from edf_ros.model._checkpoint import (
    CHECKPOINT_FORMAT_VERSION,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
)
from edf_ros.model._config import EDFConfig, EncoderConfig, FieldConfig
from edf_ros.model._edf import EDFModel, GraspEncoding, SceneEncoding
from edf_ros.model._encoder import EquivariantEncoder
from edf_ros.model._field import DescriptorField, PointFeatures
from edf_ros.model._wigner import WignerD, rotate_irreps

__all__ = [
    "CHECKPOINT_FORMAT_VERSION",
    "CheckpointError",
    "DescriptorField",
    "EDFConfig",
    "EDFModel",
    "EncoderConfig",
    "EquivariantEncoder",
    "FieldConfig",
    "GraspEncoding",
    "PointFeatures",
    "SceneEncoding",
    "WignerD",
    "load_checkpoint",
    "load_model_config",
    "rotate_irreps",
    "save_checkpoint",
]


def load_model_config(path, section: str | None = None) -> EDFConfig:
    """Load an :class:`EDFConfig` from YAML (e.g. ``config/model.yaml``, section ``pick``)."""
    from edf_ros.config import load_config

    return load_config(EDFConfig, path, section)
