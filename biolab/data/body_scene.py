"""Foveation pairs in the live body scene: the cannon's ball seen by the seated human's own eyes.

Why a second scene
------------------
The paper's foveation networks learn from a sphere on a black background (``scenes/foveation.xml``).
Looking out of the seated body (:class:`biolab.bridge.BodyScene`) the eyes see a grey sky, the
floor, the stool, the cannon and their own limbs; networks trained on the empty scene answer
with nonsense there (the 300k-pair default network's (Δθ, Δφ) stays near (40°, 10°) wherever
the ball is; docs/cannon.md). So the cannon's networks learn from this scene: the same
label (:mod:`biolab.data.targets`), the same dataset format (``biolab.foveation/1``, trained by
the same :func:`biolab.train.fit`), with ``scene = "body"``.

Geometry
--------
The body is built with :func:`biolab.body.build_body` (defaults) and seated at rest, its neck
at its tone; the "head frame" of :mod:`biolab.data.targets` is the ``head_eyes`` site's frame,
in which the eye centres sit at ±IPD/2 on x, as in the sphere scene. Targets are drawn there
(:data:`BODY_RANGES`) and the cannon's last ball is put at each one (weightless, no contacts:
:func:`biolab.reaching.show_target`). A render call cannot give its views different scenes, so
the ``pairs_per_call`` pairs of one call share their target (``sample_targets(share=…)``) and
differ in their gazes. Each call also draws, from its own seed, a posture of the arms and legs
(:func:`biolab.control.sample_posture`; with probability ``rest_share``, or when no posture
clear of the other limbs is found, a limb stays seated), so
the networks learn to tell the ball from the body's own moving limbs. The ball keeps the
cannon's radius and red (the bridge tessellates the geoms once).
"""

from __future__ import annotations

import numpy as np

from ..errors import BiolabError, check_range
from ..eye import poses as eye_poses
from .synthesis import render_calls
from .targets import TargetRanges

#: The scene name that selects this renderer in :class:`biolab.data.SynthConfig`.
BODY_SCENE = "body"


def _body_ranges() -> TargetRanges:
    from ..body.defaults import BALL_RADIUS
    from ..bridge.colors import part_color

    # Ball centres where the cannon's shots fly: from the muzzle 2.5 m ahead down to the limbs'
    # reach in front of the chest and knees, below the eyes; gazes within the eyes' joint
    # range (φ ±45°) and eccentricities within 60°, the loop's field.
    return TargetRanges(radius_m=(BALL_RADIUS, BALL_RADIUS), distance_m=(0.25, 2.8),
                        azimuth_deg=(-45.0, 45.0), elevation_deg=(-40.0, 20.0), ecc_max_deg=60.0,
                        max_gaze_phi_deg=45.0,
                        colors=(tuple(part_color("ball", "parts")),))


#: The randomisation of the body scene's pairs (module docstring).
BODY_RANGES = _body_ranges()


class BodyPairRenderer:
    """Renders (n, 2, F) ONVs of pairs of the seated body's eyes looking at the cannon's ball.

    The interface of :class:`biolab.data.PairRenderer`, except that the ``pairs_per_call``
    pairs of a render call share one target (``shared_target``).

    Parameters
    ----------
    batch:
        Views per render call (even: left and right eye of ``batch // 2`` pairs).
    spp:
        Samples per photoreceptor.
    layout, layout_params, retina_seed:
        Both eyes' retina.
    rest_share:
        Probability that a limb keeps its seated posture in a render call.
    variant:
        Mitsuba variant or mode; default the active one.
    """

    shared_target = True

    def __init__(self, batch: int = 16, spp: int = 1, layout: str = "noisy_log_polar",
                 layout_params: dict | None = None, retina_seed: int = 0, rest_share: float = 0.3,
                 variant: str | None = None):
        from ..body import build_body
        from ..bridge import BodyScene
        from ..render import RetinaRenderer

        self.batch = check_range("synthesis", "batch", batch, 2, 1 << 16, integer=True)
        if self.batch % 2:
            raise BiolabError(f"synthesis: batch={batch} must be even (a left and a right view per pair)")
        self.pairs_per_call = self.batch // 2
        self.rest_share = check_range("synthesis", "rest_share", rest_share, 0, 1)
        self.body = body = build_body()
        self.tone = body.neck_tone()
        self.scene = BodyScene(body.model, body.data, body.geom_parts, variant=variant)
        eyes = body.eyes(layout=layout, layout_params=dict(layout_params or {}), seed=retina_seed)
        self.eyes = eyes
        self.head = body.head_pose()          # the neck does not move when the limbs do
        self.renderer = RetinaRenderer(self.scene.scene, list(eyes) * self.pairs_per_call, spp=spp,
                                       variant=variant)
        self.features = self.renderer.retinas[0].n * (3 if self.renderer.mode == "rgb" else 1)
        self._positions = np.array([e.position for e in eyes])

    def _pose_body(self, rng: np.random.Generator, target) -> None:
        from ..body.groups import LIMBS
        from ..control import sample_posture
        from ..control.evaluate import SPANS
        from ..reaching import show_target

        body = self.body
        body.reset()
        for limb in LIMBS:
            if rng.uniform() >= self.rest_share:
                seated = body.data.qpos.copy()
                try:
                    sample_posture(body.model, body.data, body.group(limb).joints, rng, span=SPANS[limb])
                except BiolabError:        # boxed in by the limbs posed before it: it stays seated
                    body.data.qpos[:] = seated
        show_target(body, self.head[:3, :3] @ np.asarray(target, float) + self.head[:3, 3])
        self.scene.sync()

    def render(self, target, radius, gaze, seeds, color=None, out=None) -> np.ndarray:
        """ONVs of ``m`` pairs, float32 (m, 2, F), or written into ``out`` (any float dtype).

        Parameters
        ----------
        target, radius, gaze:
            (m, 3) head-frame ball centres (m; every ``pairs_per_call`` consecutive pairs share
            one), (m,) radii (ignored: the cannon's ball), (m, 2, 2) per-eye (θ, φ) degrees.
        seeds:
            One seed per render call: the sampler's and the limb postures'.
        color:
            Ignored: the ball keeps the cannon's red.
        out:
            An (m, 2, F) array to fill.
        """
        target, gaze = np.asarray(target, float), np.asarray(gaze, float)
        out, calls = render_calls(len(target), self.pairs_per_call, self.features, seeds, out)
        per = self.pairs_per_call
        for c, s, idx in calls:
            if not np.allclose(target[s], target[s.start]):
                raise BiolabError("body scene: the pairs of one render call must share their target; "
                                  "draw them with sample_targets(share=pairs_per_call)")
            self._pose_body(np.random.default_rng(int(seeds[c])), target[s.start])
            g = gaze[idx].reshape(-1, 2)
            poses = eye_poses(np.tile(self._positions, (per, 1)), g[:, 0], g[:, 1], self.head)
            self.renderer.render_array(poses, seed=int(seeds[c]), out=out[s].reshape(2 * (s.stop - s.start), -1))
        return out
