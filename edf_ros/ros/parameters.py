"""ROS parameters <-> core config dataclasses: one declaration mechanism for every node.

Every field of the node's config dataclass becomes a parameter with the
dataclass default (nested dataclasses as ``section.field``); the YAML files in
``config/`` override them. Values are validated once, by the dataclass.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, TypeVar

from rclpy.node import Node
from rclpy.parameter import Parameter

from edf_ros.config import config_from_dict

__all__ = ["declare_config"]

T = TypeVar("T")


def _ros_default(value: Any, annotation: Any) -> Any:
    if isinstance(value, tuple):
        args = typing.get_args(annotation)
        if args and args[0] is float:
            return [float(v) for v in value]
        return list(value)
    return value


def _declare(node: Node, cls: type, prefix: str) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    defaults = cls()
    values: dict[str, Any] = {}
    for field in dataclasses.fields(cls):
        name, default = field.name, getattr(defaults, field.name)
        annotation = hints[name]
        if dataclasses.is_dataclass(annotation):
            values[name] = _declare(node, annotation, f"{prefix}{name}.")
            continue
        ros_default = _ros_default(default, annotation)
        if ros_default == [] and typing.get_args(annotation)[:1] == (float,):
            # an empty list has no ROS type of its own (rclpy takes it for bytes)
            ros_default = Parameter.Type.DOUBLE_ARRAY
        value = node.declare_parameter(prefix + name, ros_default).value
        if value is None:  # typed, no value given: the dataclass default
            value = default
        values[name] = (
            list(value)
            if not isinstance(value, (str, bytes)) and hasattr(value, "__len__")
            else value
        )
    return values


def declare_config(node: Node, cls: type[T], prefix: str = "") -> T:
    """Declare ``cls``'s fields as parameters of ``node`` and build the validated config.

    Raises:
        ConfigError: a parameter value is invalid (the message names it).
    """
    return config_from_dict(cls, _declare(node, cls, prefix), where=node.get_name())
