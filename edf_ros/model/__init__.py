"""The EDF model: equivariant encoders, key/query descriptor fields and the SE(3) energy.

Typical use (the sampler and trainer)::

    model = EDFModel(load_model_config("config/model.yaml", "place"))
    scene = model.encode_scene(scene_cloud)          # once per observation
    grasp = model.encode_grasp(grasp_cloud)          # once per grasp (None for pick)
    e = model.energy(poses, scene, grasp)            # (B,) for poses (B, 4, 4), metres

Imports no ROS, no simulator. Design and trade-offs: :mod:`edf_ros.model._edf`
(energy, query side), :mod:`._field` (key/query fields), :mod:`._encoder`,
:mod:`._neighbors`, :mod:`._wigner`. Speed: ``python -m edf_ros.model.benchmark``.
"""

# first: e3nn imported without start-up costs edf_ros does not use (see the module)
from edf_ros.model import _e3nn_startup  # noqa: F401, I001
from edf_ros.model._checkpoint import (
    CHECKPOINT_FORMAT_VERSION,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
)
from edf_ros.model._config import EDFConfig, EncoderConfig, FieldConfig
from edf_ros.model._conv_kernel import load_kernels
from edf_ros.model._edf import EDFModel, GraspEncoding, SceneEncoding
from edf_ros.model._encoder import EquivariantEncoder
from edf_ros.model._field import DescriptorField, PointFeatures
from edf_ros.model._field_kernel import kernel_enabled as field_kernel_enabled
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
    "field_kernel_enabled",
    "load_checkpoint",
    "load_kernels",
    "load_model_config",
    "rotate_irreps",
    "save_checkpoint",
]


def load_model_config(path, section: str | None = None) -> EDFConfig:
    """Load an :class:`EDFConfig` from YAML (e.g. ``config/model.yaml``, section ``pick``)."""
    from edf_ros.config import load_config

    return load_config(EDFConfig, path, section)
