"""The cannon's video: the external view, muscles coloured by activation, beside both retinas.

A :class:`VideoRecorder` is the loop's per-vision-frame hook (``CannonLoop.recorder``): for the
shots it records, every ``stride``-th vision frame becomes one picture made of the external view
(:func:`biolab.bridge.picture.external_view`) and the two response maps of the very ONVs the
networks saw that frame (:func:`biolab.viz.response_image`), so the three panels are
frame-synchronised by construction. :meth:`VideoRecorder.save` writes an animated GIF (Pillow;
no video codec needed) whose frame duration is the frames' simulated spacing: it plays in
simulated real time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import check_range

#: Defaults of the video, in one place: pixels of the external view and of each retina panel,
#: samples per pixel (32: at 8 the sky's emitter samples speckle the floor; 0.3 s a frame on 2
#: cores), vision frames per video frame.
VIDEO = dict(size=(360, 270), retina=270, spp=32, stride=2)


class VideoRecorder:
    """Collects the frames of the recorded shots (module docstring).

    Parameters
    ----------
    shots:
        Indices of the shots to record.
    size, retina, spp, stride:
        See :data:`VIDEO`.
    """

    def __init__(self, shots, size=VIDEO["size"], retina: int = VIDEO["retina"], spp: int = VIDEO["spp"],
                 stride: int = VIDEO["stride"]):
        self.shots = {int(s) for s in shots}
        self.size = tuple(int(v) for v in size)
        self.retina = check_range("video", "retina", retina, 16, 2048, integer=True)
        self.spp = check_range("video", "spp", spp, 1, 4096, integer=True)
        self.stride = check_range("video", "stride", stride, 1, 1000, integer=True)
        self.frames: list[np.ndarray] = []
        self.spacing_s = None
        self._count = 0

    def __call__(self, loop, shot, time: float, onv: np.ndarray) -> None:
        if shot.index not in self.shots:
            return
        self._count += 1
        if (self._count - 1) % self.stride:
            return
        from ..bridge.picture import colour_by_activation, display_image, external_view
        from ..viz import response_image, white_point

        self.spacing_s = self.stride / loop.vision_hz
        scene, body = loop.scene, loop.body
        colour_by_activation(scene)
        eyes = body.eyes(**loop.eye_params)
        outside = display_image(external_view(scene, eyes, size=self.size, spp=self.spp, seed=self._count))
        retinas = [e.retina for e in eyes]
        white = white_point([onv[0], onv[1]], retinas)
        maps = [response_image(onv[k], retinas[k], size=self.retina, white=white) for k in range(2)]
        h = max(outside.shape[0], self.retina)
        panels = [np.pad(p, ((0, h - p.shape[0]), (0, 4), (0, 0))) for p in (outside, *maps)]
        picture = (np.clip(np.concatenate(panels, axis=1), 0, 1) * 255).astype(np.uint8)
        captions = (f"shot {shot.index}  t = {time:.2f} s  muscles by activation", "left retina", "right retina")
        self.frames.append(_caption(picture, captions, [0, outside.shape[1] + 4, outside.shape[1] + self.retina + 8]))
        scene.set_activation(None)       # the retinas see the body's plain colours

    def save(self, path) -> Path | None:
        """Write the GIF (None when nothing was recorded)."""
        if not self.frames:
            return None
        from PIL import Image

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        # each frame's own 256-colour palette, undithered: GIF's default dithering speckles the
        # smooth floor and sky like render noise
        images = [Image.fromarray(f).quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
                  for f in self.frames]
        images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                       duration=int(round(1000 * self.spacing_s)), optimize=False)
        return path


def _caption(picture: np.ndarray, texts, lefts) -> np.ndarray:
    """``picture`` with each text written at the top left of its panel (white on a dark band)."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(picture)
    draw = ImageDraw.Draw(image)
    for text, left in zip(texts, lefts):
        box = draw.textbbox((left + 4, 3), text)
        draw.rectangle((box[0] - 2, box[1] - 2, box[2] + 2, box[3] + 2), fill=(20, 20, 20))
        draw.text((left + 4, 3), text, fill=(255, 255, 255))
    return np.asarray(image)
