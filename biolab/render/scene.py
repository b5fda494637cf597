"""Loading Mitsuba scenes with one-line errors, and moving objects between batches."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..backend import use_variant
from ..errors import BiolabError
from ..resources import scene_path, scenes_dir


def load_scene(scene, **params):
    """Load a scene: a bundled name (``"foveation"``), an XML path, a dict or an ``mi.Scene``.

    Meshes are not merged (``optimize=False``) so every shape keeps its own id and can move.

    Parameters
    ----------
    scene:
        What to load.
    **params:
        Values for ``$name`` parameters of the XML file.

    Raises
    ------
    BiolabError
        A missing file, malformed XML or a scene Mitsuba refuses, in one line.
    """
    import mitsuba as mi

    active = use_variant()
    if isinstance(scene, mi.Scene):
        return scene
    if hasattr(scene, "variant_name") and callable(getattr(scene, "variant_name")):
        raise BiolabError(f"this scene was loaded in variant {scene.variant_name()}, not the active "
                          f"{active}; load it again after choosing the variant")
    if isinstance(scene, dict):
        return _guard(lambda: mi.load_dict(scene, optimize=False), "the scene dict")
    path = Path(scene)
    if not path.suffix and not path.exists():
        path = scene_path(str(scene))
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in scenes_dir().glob("*.xml")))
        raise BiolabError(f"no scene file {str(scene)!r}; give an XML path or a bundled scene: {known}")
    return _guard(lambda: mi.load_file(str(path), optimize=False, **params), str(path))


def _guard(load, what: str):
    try:
        return load()
    except BiolabError:
        raise
    except Exception as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        # Mitsuba prefixes its messages with a call-site banner; the last line says what is wrong.
        reason = lines[-1] if lines else type(exc).__name__
        # A BiolabError raised inside a Python plugin (the retina sensor refusing a layout)
        # reaches us wrapped in Mitsuba's RuntimeError, its last traceback line reading
        # "BiolabError: <message>": keep the message, drop the class name.
        reason = _WRAPPED.sub("", reason, count=1)
        raise BiolabError(f"cannot load {what}: {reason}") from None


_WRAPPED = re.compile(r"^(?:[\w.]+\.)?BiolabError: ")


class SceneObjects:
    """Move a loaded scene's shapes by id between renders, without recompiling the kernel.

    Example
    -------
    >>> objects = SceneObjects(scene)
    >>> objects.move("target", position=(0.1, -0.05, 1.0), radius=0.04)
    """

    def __init__(self, scene):
        import mitsuba as mi

        self.scene = scene
        self.params = mi.traverse(scene)

    def ids(self) -> list[str]:
        """Ids of the shapes that can move (those with a ``to_world`` parameter)."""
        return sorted({k[: -len(".to_world")] for k in self.params.keys() if k.endswith(".to_world")})

    def to_world(self, shape_id: str) -> np.ndarray:
        """The 4×4 object-to-world transform of ``shape_id``."""
        return np.asarray(self.params[self._key(shape_id)].matrix.numpy(), dtype=float).reshape(4, 4)

    def position(self, shape_id: str) -> np.ndarray:
        """Where ``shape_id``'s local origin (a sphere's centre) is, metres."""
        return self.to_world(shape_id)[:3, 3]

    def move(self, shape_id: str, *, position=None, radius: float | None = None) -> None:
        """Place ``shape_id`` at ``position`` and/or give a sphere the ``radius`` (metres)."""
        import mitsuba as mi

        m = self.to_world(shape_id)
        scale = np.linalg.norm(m[:3, :3], axis=0)
        if radius is not None:
            if not (np.isfinite(radius) and radius > 0):
                raise BiolabError(f"radius={radius!r} of {shape_id!r} must be a positive number (metres)")
            m[:3, :3] *= radius / scale
        if position is not None:
            pos = np.asarray(position, dtype=float)
            if pos.shape != (3,) or not np.isfinite(pos).all():
                raise BiolabError(f"position {position!r} of {shape_id!r} must be three finite numbers x,y,z")
            m[:3, 3] = pos
        self.params[self._key(shape_id)] = mi.Transform4f(m.tolist())
        self.params.update()

    def _key(self, shape_id: str) -> str:
        key = f"{shape_id}.to_world"
        if key not in self.params:
            raise BiolabError(f"the scene has no movable shape {shape_id!r}; it has: {', '.join(self.ids()) or 'none'}")
        return key
