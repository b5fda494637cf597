"""Fixed input stages between the optic nerve and a vision DNN: what the network is shown.

The paper's networks read the raw ONV, the photoreceptors' RGB irradiance, and learn from a
sphere on black. Looking out of the seated body (the cannon's scene) the retina also sees the
sky, the floor, the stool and the body's own moving limbs; the ball is a few photoreceptors
among thousands of bright, varied ones. Trained on the raw ONV, the paper's network learnt there
almost nothing beyond the fovea (median error larger than the ball's eccentricity from 2° out,
100k pairs; docs/cannon.md).

Primate retinas do not send irradiance down the optic nerve: ganglion cells send contrasts,
among them the red-green opponent signal of the midget pathway, in which a red object pops out
of a grey or skin-coloured surround. :class:`RedOn` is that signal for the cannon's red ball,
the rectified ``R − max(G, B)`` of each photoreceptor (ON cells: only the positive half), one
value per photoreceptor. With it the same network and data foveate to 0.21° median within 1° and
0.9° at 2-5° (docs/cannon.md). It is a prior about the target's colour, so networks for
targets of any colour (the sphere scene's greys and tints) keep :class:`RawOnv`.
:class:`Luminance` is the achromatic signal of the parasol pathway, one value per photoreceptor
too: the cannon's limb vision networks read it (they must see the limbs, to which red-ON is
blind), so that all 10 vision DNNs of a control step take 3,600 inputs (docs/limb_vision.md).

Fronts have no parameters: a trained model stores only the front's name
(:func:`biolab.train.load_model` rebuilds it), and :func:`make_front` is the registry.
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import BiolabError


class RawOnv(nn.Module):
    """The ONV as rendered: the paper's input."""

    name = "raw"

    def out_features(self, in_features: int) -> int:
        """Width of the network's input for an ONV of ``in_features`` values."""
        return int(in_features)

    def forward(self, onv: torch.Tensor) -> torch.Tensor:
        return onv


class _OnePerPhotoreceptor(nn.Module):
    """A front that turns each photoreceptor's (R, G, B) into one value. The ONV is channel-major
    (``[R1…RN, G1…GN, B1…BN]``, :mod:`biolab.render.optic_nerve`), so a 3N-value ONV gives N values."""

    name = ""

    def out_features(self, in_features: int) -> int:
        if in_features % 3:
            raise BiolabError(f"the {self.name} front needs an RGB ONV (3 values per photoreceptor), got "
                              f"{in_features} values; use front='raw' for other inputs")
        return in_features // 3


class RedOn(_OnePerPhotoreceptor):
    """Red-ON opponent channel: ``max(R − max(G, B), 0)`` per photoreceptor of an RGB ONV."""

    name = "red_on"

    def forward(self, onv: torch.Tensor) -> torch.Tensor:
        r, g, b = onv.unflatten(-1, (3, -1)).unbind(-2)
        return torch.relu(r - torch.maximum(g, b))


class Luminance(_OnePerPhotoreceptor):
    """Achromatic channel: the luminance ``Y = 0.2126 R + 0.7152 G + 0.0722 B`` of each
    photoreceptor (Rec. 709 weights of the linear sRGB primaries the ONV is rendered in), one value
    per photoreceptor.

    The parasol (magnocellular) pathway's signal: shapes and positions without colour. The limb
    vision networks need it where the red-ON channel is blind: the lab's body colours each part
    (:data:`biolab.bridge.PART_COLORS`), and the green and blue arms give no red-ON response.
    """

    name = "luminance"
    WEIGHTS = (0.2126, 0.7152, 0.0722)

    def forward(self, onv: torch.Tensor) -> torch.Tensor:
        r, g, b = onv.unflatten(-1, (3, -1)).unbind(-2)
        wr, wg, wb = self.WEIGHTS
        return wr * r + wg * g + wb * b


#: Front name → class.
FRONTS = {cls.name: cls for cls in (RawOnv, RedOn, Luminance)}


def make_front(name: str = "raw") -> nn.Module:
    """The front called ``name`` (a key of :data:`FRONTS`)."""
    if name not in FRONTS:
        raise BiolabError(f"unknown input front {name!r}; choose one of {', '.join(FRONTS)}")
    return FRONTS[name]()
