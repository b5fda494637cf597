"""Where the lab's data folders are, in a source checkout and in an installed wheel.

The wheel carries ``plugins/``, ``scenes/`` and ``models/`` inside the package
(``biolab/plugins``, ``biolab/scenes``, ``biolab/models``); a checkout (or an editable install)
keeps them at the repository root.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    inside = _PACKAGE / name
    return inside if inside.is_dir() else _PACKAGE.parent / name


def plugins_dir() -> Path:
    """The folder of the lab's own plugins (the Mitsuba sensor, example layouts)."""
    return _data_dir("plugins")


def scenes_dir() -> Path:
    """The folder of the lab's Mitsuba XML scenes."""
    return _data_dir("scenes")


def models_dir() -> Path:
    """The folder of the trained networks that ship with the lab (``models/README.md``)."""
    return _data_dir("models")


def scene_path(name: str) -> Path:
    """Path of a bundled scene given its name (``"foveation"``) or file name."""
    path = scenes_dir() / (name if name.endswith(".xml") else f"{name}.xml")
    return path
