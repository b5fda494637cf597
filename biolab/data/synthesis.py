"""Rendering both eyes' ONVs of many (target, gaze) pairs: one kernel, B views per call.

One sphere, many pairs per kernel
---------------------------------
The scene has one sphere, so a render call cannot move it to a different place for each of its
B views. Instead every pair keeps the sphere where the scene has it (centre ``c``, radius
``R``) and places its two eyes: a pair asking for a sphere of radius ``r`` at head-frame centre
``t`` puts each eye (head-frame centre ``p``) at world position ``c + (R / r) (p − t)`` with
its gaze rotation unchanged. This similarity transform preserves every angle each eye sees —
the sphere's direction, angular size and the gaze — and a pinhole at the eye's centre makes
the ONV depend on nothing else than those angles and the light. The light keeps its world
position, i.e. its direction from the sphere: the sphere is lit the same way in every pair
(above, left and from behind the viewer in the bundled scene), as in the paper's Phong
renderer with a fixed light. The sphere's colour is a scene parameter: one per render call.
"""

from __future__ import annotations

import numpy as np

from ..errors import BiolabError, check_range
from ..eye import poses as eye_poses
from .targets import EYE_POSITIONS

#: Defaults of the synthesis, in one place.
DEFAULT_SCENE = "foveation"
DEFAULT_LAYOUT = "noisy_log_polar"
DEFAULT_SPP = 4
DEFAULT_BATCH = 256          # views per render call (= 128 pairs); the ONV rate saturates near 128
TARGET_ID = "target"


class PairRenderer:
    """Renders (n, 2, F) ONVs of pairs of eyes looking at one sphere in many configurations.

    Parameters
    ----------
    batch:
        Views per render call (even: left and right eye of ``batch // 2`` pairs).
    spp:
        Samples per photoreceptor.
    layout, layout_params, retina_seed:
        Both eyes' retina (``biolab.Binocular(layout=…, seed=retina_seed)``).
    scene:
        A scene with a sphere of id ``"target"`` (default: the bundled ``foveation``).
    variant:
        Mitsuba variant or mode; default the active one.
    """

    def __init__(self, batch: int = DEFAULT_BATCH, spp: int = DEFAULT_SPP, layout: str = DEFAULT_LAYOUT,
                 layout_params: dict | None = None, retina_seed: int = 0, scene=DEFAULT_SCENE,
                 variant: str | None = None):
        from ..eye import Binocular
        from ..render import RetinaRenderer, SceneObjects, load_scene

        self.batch = check_range("synthesis", "batch", batch, 2, 1 << 16, integer=True)
        if self.batch % 2:
            raise BiolabError(f"synthesis: batch={batch} must be even (a left and a right view per pair)")
        self.pairs_per_call = self.batch // 2
        self.scene = load_scene(scene)
        self.objects = SceneObjects(self.scene)
        if TARGET_ID not in self.objects.ids():
            raise BiolabError(f"the scene needs a sphere with id {TARGET_ID!r}; it has: "
                              f"{', '.join(self.objects.ids()) or 'no movable shapes'}")
        m = self.objects.to_world(TARGET_ID)
        self.center = m[:3, 3].copy()
        self.radius = float(np.linalg.norm(m[:3, 0]))
        self._color_key = next((k for k in self.objects.params.keys()
                                if k.startswith(f"{TARGET_ID}.") and k.endswith("reflectance.value")), None)
        left, right = Binocular(layout=layout, layout_params=dict(layout_params or {}), seed=retina_seed)
        self.eyes = (left, right)
        # frozen: the sphere moves and changes colour through traversed parameters only
        self.renderer = RetinaRenderer(self.scene, [left, right] * self.pairs_per_call, spp=spp, variant=variant,
                                       frozen=True)
        self.features = self.renderer.retinas[0].n * (3 if self.renderer.mode == "rgb" else 1)
        self._color = None

    def set_color(self, rgb) -> None:
        """The sphere's diffuse reflectance (RGB in [0, 1]) for the following renders."""
        rgb = tuple(float(c) for c in rgb)
        if rgb == self._color:
            return
        if self._color_key is None:
            raise BiolabError(f"the scene's {TARGET_ID!r} has no diffuse reflectance to colour")
        import mitsuba as mi

        self.objects.params[self._color_key] = mi.Color3f(*rgb)
        self.objects.params.update()
        self._color = rgb

    def _positions(self, target, radius) -> np.ndarray:
        scale = self.radius / np.asarray(radius, dtype=float)
        return self.center + scale[:, None, None] * (EYE_POSITIONS[None] - np.asarray(target)[:, None, :])

    def poses(self, target: np.ndarray, radius: np.ndarray, gaze: np.ndarray) -> list:
        """The ``2 m`` Eyes (left, right per pair) that see ``m`` pairs as asked (module docstring)."""
        pos = self._positions(target, radius)
        return [self.eyes[e].moved(pos[i, e]).rotated(gaze[i, e, 0], gaze[i, e, 1])
                for i in range(len(pos)) for e in (0, 1)]

    def pose_matrices(self, target: np.ndarray, radius: np.ndarray, gaze: np.ndarray) -> np.ndarray:
        """The world transforms ``(2 m, 4, 4)`` of :meth:`poses`' eyes, computed at once."""
        pos = self._positions(target, radius).reshape(-1, 3)
        gaze = np.asarray(gaze, dtype=float).reshape(-1, 2)
        head = self.eyes[0].head
        if any(e.head != head for e in self.eyes):
            raise BiolabError("synthesis: both eyes must share one head transform")
        return eye_poses(pos, gaze[:, 0], gaze[:, 1], head)

    def render(self, target, radius, gaze, seeds, color=None, out=None) -> np.ndarray:
        """ONVs of ``m`` pairs, float32 (m, 2, F), or written into ``out`` (any float dtype).

        Parameters
        ----------
        target, radius, gaze:
            (m, 3) head-frame sphere centres (m), (m,) radii (m), (m, 2, 2) per-eye (θ, φ) deg.
        seeds:
            One sampler seed per render call (``ceil(m / pairs_per_call)`` of them): the ONVs
            depend only on these and the poses.
        color:
            The sphere's reflectance for every call, or None to keep the current one.
        out:
            An (m, 2, F) array to fill (the dataset's float16 chunk: one conversion, no copy).
        """
        if color is not None:
            self.set_color(color)
        out, calls = render_calls(len(radius), self.pairs_per_call, self.features, seeds, out)
        for c, s, idx in calls:
            poses = self.pose_matrices(np.asarray(target)[idx], np.asarray(radius)[idx], np.asarray(gaze)[idx])
            self.renderer.render_array(poses, seed=int(seeds[c]), out=out[s].reshape(2 * (s.stop - s.start), -1))
        return out


def render_calls(m: int, per: int, features: int, seeds, out=None):
    """The output array and the render calls of ``m`` pairs, ``per`` pairs a call.

    Returns ``(out, calls)``: ``out`` the given (m, 2, F) array (checked) or a new float32 one;
    ``calls`` a list of (call index, slice of its pairs, the ``per`` pair indices it renders). A
    short last call repeats its first pair to fill the kernel's fixed batch.
    """
    n_calls = -(-m // per)
    if len(seeds) < n_calls:
        raise BiolabError(f"{m} pairs need {n_calls} render seeds; got {len(seeds)}")
    if out is None:
        out = np.empty((m, 2, features), dtype=np.float32)
    elif out.shape != (m, 2, features) or not out.flags.c_contiguous:
        raise BiolabError(f"out has shape {out.shape}; it must be a C-contiguous {(m, 2, features)}")
    calls = []
    for c in range(n_calls):
        s = slice(c * per, min(m, (c + 1) * per))
        calls.append((c, s, np.r_[np.arange(s.start, s.stop), np.full(per - (s.stop - s.start), s.start)]))
    return out, calls
