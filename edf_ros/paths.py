"""Where the shipped configuration files and models are, in a checkout or an install.

A source checkout (or an editable install) has ``config/`` and ``models/``
beside the ``edf_ros`` package; a colcon/pip install puts them under
``share/edf_ros/``.
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["config_path", "models_dir", "share_dir"]

_SOURCE_ROOT = Path(__file__).resolve().parents[1]


def share_dir() -> Path:
    """The package's data folder: the checkout root, or ``<prefix>/share/edf_ros``."""
    if (_SOURCE_ROOT / "config").is_dir() and (_SOURCE_ROOT / "package.xml").exists():
        return _SOURCE_ROOT
    for prefix in (
        Path(sys.prefix),
        *(Path(p).parents[3] for p in sys.path if "site-packages" in p),
    ):
        candidate = prefix / "share" / "edf_ros"
        if (candidate / "config").is_dir():
            return candidate
    raise FileNotFoundError("cannot find edf_ros's config/ folder (checkout or share/edf_ros)")


def config_path(name: str) -> Path:
    """Path of a shipped config file, e.g. ``config_path("sampling.yaml")``."""
    return share_dir() / "config" / name


def models_dir() -> Path:
    """Folder of the shipped models, one subfolder per task (``models/mug``)."""
    return share_dir() / "models"
