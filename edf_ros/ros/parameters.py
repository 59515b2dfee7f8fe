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


_ARRAY_TYPES = {
    float: Parameter.Type.DOUBLE_ARRAY,
    int: Parameter.Type.INTEGER_ARRAY,
    str: Parameter.Type.STRING_ARRAY,
    bool: Parameter.Type.BOOL_ARRAY,
}


def _ros_default(value: Any, annotation: Any) -> Any:
    """The ROS default of a field: lists for tuples; for an empty tuple, its array type
    (an empty list has no ROS type of its own: rclpy takes it for bytes)."""
    if isinstance(value, tuple):
        args = typing.get_args(annotation)
        item = args[0] if args else None
        if not value and item in _ARRAY_TYPES:
            return _ARRAY_TYPES[item]
        if item is float:
            return [float(v) for v in value]
        return list(value)
    return value


def _declare(node: Node, cls: type, prefix: str, defaults: Any = None) -> dict[str, Any]:
    """Declare ``cls``'s fields; ``defaults`` is the instance holding their defaults (a
    nested field's default is its parent's, which may differ from ``cls()``)."""
    hints = typing.get_type_hints(cls)
    defaults = cls() if defaults is None else defaults
    values: dict[str, Any] = {}
    for field in dataclasses.fields(cls):
        name, default = field.name, getattr(defaults, field.name)
        annotation = hints[name]
        if dataclasses.is_dataclass(annotation):
            values[name] = _declare(node, annotation, f"{prefix}{name}.", default)
            continue
        value = node.declare_parameter(prefix + name, _ros_default(default, annotation)).value
        if value is None:  # declared by type only, no value given: the dataclass default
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
