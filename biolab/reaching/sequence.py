"""Frames of a reach rendered like the paper's Fig. 8: the external view with muscles coloured by
activation, and what both retinas see at the same instants.

Each frame restores the episode's recorded state into the body, poses the bridge's scene from it
(:class:`biolab.bridge.BodyScene`), colours the parts the retinas see by their mean activation,
renders both retinas (:meth:`BodyScene.render`) and the external view
(:func:`biolab.bridge.picture.external_view`) from one camera fixed for the whole sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BiolabError, check_range
from .episode import ReachEpisode

#: Defaults of the sequences' pictures, in one place: external view size (pixels) and samples
#: per pixel, samples per photoreceptor, the camera's azimuth (degrees to the complex's side) and
#: distance (metres).
SEQUENCE = dict(size=(270, 330), spp=16, retina_spp=4, azimuth=35.0, distance=2.0)


@dataclass
class ReachSequence:
    """Rendered frames of a :class:`~biolab.reaching.ReachEpisode` (make one with :meth:`render`).

    Attributes
    ----------
    episode:
        The episode the frames come from.
    images:
        Per frame, the external view, (H, W, 3) linear RGB.
    onvs:
        Per frame, both retinas' :class:`~biolab.render.OpticNerve` (or ``None`` without retinas).
    camera:
        (origin, target) of the external view, world metres.
    effector:
        (K, 3) end-effector position at each frame, metres.
    """

    episode: ReachEpisode
    images: list
    onvs: list
    camera: tuple
    effector: np.ndarray

    @classmethod
    def render(cls, body, episode: ReachEpisode, scene=None, *, size=SEQUENCE["size"], spp: int = SEQUENCE["spp"],
               retina_spp: int = SEQUENCE["retina_spp"], retinas: bool = True,
               azimuth: float | None = None, seed: int = 0) -> "ReachSequence":
        """Render every recorded frame of ``episode``.

        Parameters
        ----------
        body:
            The :class:`biolab.body.Body` the episode ran on (its data is left at the last frame).
        episode:
            A :class:`~biolab.reaching.ReachEpisode` with frames (``run_reach(..., frame_times=...)``).
        scene:
            The body's :class:`~biolab.bridge.BodyScene`, or ``None`` to build one (keep one per
            process for speed: see the bridge's notes).
        size, spp:
            External view in pixels (width, height) and samples per pixel.
        retina_spp, retinas:
            Samples per photoreceptor, and whether to render the retinas at all.
        azimuth:
            Camera azimuth, degrees to the body's left; default ``SEQUENCE["azimuth"]`` on the
            complex's side (a right arm or leg is seen from the right).
        seed:
            Sampler seed.
        """
        from ..bridge import BodyScene
        from ..bridge.picture import camera_pose, colour_by_activation, external_view

        if not episode.frames:
            raise BiolabError("reach: the episode kept no frames; run it with frame_times=(0, 0.3, ...)")
        retina_spp = check_range("reach", "retina_spp", retina_spp, 1, 65536, integer=True)
        m, d = body.model, body.data
        if scene is None:
            scene = BodyScene(m, d, body.geom_parts)
        elif scene.model is not m or scene.data is not d:
            raise BiolabError("reach: the scene must be built on this body's model and data "
                              "(BodyScene(body.model, body.data, body.geom_parts))")
        if azimuth is None:
            azimuth = -SEQUENCE["azimuth"] if episode.group.startswith("right") else SEQUENCE["azimuth"]
        site = body.group(episode.group).end_effector_site
        images, onvs, effector, camera = [], [], [], None
        for k, state in enumerate(episode.frames):
            state.restore(m, d)
            if camera is None:
                camera = camera_pose(scene, azimuth=azimuth, distance=SEQUENCE["distance"])  # from the first frame, then fixed
            colour_by_activation(scene)
            eyes = body.eyes()
            onvs.append(scene.render(eyes, spp=retina_spp, seed=seed + k) if retinas else None)
            images.append(external_view(scene, eyes, size=size, spp=spp, origin=camera[0], target=camera[1],
                                        seed=seed + k))
            effector.append(d.site_xpos[site].copy())
        return cls(episode, images, onvs, camera, np.array(effector))

    @property
    def times(self) -> np.ndarray:
        """Instant of each frame, seconds since the start."""
        return np.array([s.time for s in self.episode.frames])

    def distances(self) -> np.ndarray:
        """Effector-to-target distance at each frame, metres."""
        return np.linalg.norm(self.effector - self.episode.reach.target, axis=1)

    def figure(self):
        """The frames side by side (external views), both retinas' response maps under each."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from ..viz import plot_response, srgb_encode, white_point

        k = len(self.images)
        with_retinas = self.onvs[0] is not None
        fig = Figure(figsize=(2.9 * k, 5.6 if with_retinas else 3.9), facecolor="black")
        FigureCanvasAgg(fig)
        grid = fig.add_gridspec(2 if with_retinas else 1, 2 * k, height_ratios=[2.2, 1] if with_retinas else None,
                                hspace=0.25, wspace=0.08)
        # One white for all frames, so brightness changes between frames are real.
        white = np.percentile(np.concatenate([im.max(axis=2).ravel() for im in self.images]), 99.0)
        if with_retinas:
            retina_white = white_point([o.onv[i] for o in self.onvs for i in range(2)],
                                       [o.retinas[i] for o in self.onvs for i in range(2)])
        for j, (image, t, dist) in enumerate(zip(self.images, self.times, self.distances())):
            ax = fig.add_subplot(grid[0, 2 * j:2 * j + 2])
            ax.imshow(srgb_encode(np.clip(image / max(white, 1e-12), 0, 1)))
            ax.set_axis_off()
            ax.set_title(f"t = {t:.2f} s, {100 * dist:.1f} cm to target", color="0.85", fontsize=9)
            if with_retinas:
                onv = self.onvs[j]
                for i in range(2):
                    axr = fig.add_subplot(grid[1, 2 * j + i])
                    plot_response(onv.onv[i], onv.retinas[i], ax=axr, white=retina_white, dot_size=1.5,
                                  title=f"{onv.eyes[i]} retina")
                    axr.set_facecolor("black")
                    axr.set_axis_off()
                    axr.title.set_color("0.85")
                    axr.title.set_fontsize(8)
        fig.suptitle(f"{self.episode.group.replace('_', ' ')}: muscles by group, brightness = activation",
                     color="0.9", fontsize=10)
        return fig

    def _repr_png_(self) -> bytes:
        from ..viz import figure_png

        return figure_png(self.figure())

    def __repr__(self) -> str:
        return f"ReachSequence({self.episode.group}, {len(self.images)} frames at {np.round(self.times, 2).tolist()} s)"
