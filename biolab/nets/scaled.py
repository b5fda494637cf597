"""A network that carries its own input and output scaling, so callers feed raw ONVs.

Training standardises inputs and targets (a fully connected net learns far better on zero-mean,
unit-spread data); the scaling is part of the trained model, stored as buffers beside the weights,
so a loaded model maps ONVs exactly as rendered to outputs in their physical units (degrees for
foveation) and no caller can forget or mismatch it.
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import BiolabError


class ScaledNet(nn.Module):
    """``out_mean + out_scale · net((x − in_mean) / in_scale)``.

    Parameters
    ----------
    net
        The network on standardised data (e.g. a :class:`~biolab.nets.VisionDNN`).
    in_mean, in_scale
        Per-input offset and spread, shape ``(in_features,)``.
    out_mean, out_scale
        Per-output offset and spread, shape ``(out_features,)``.
    """

    def __init__(self, net: nn.Module, in_mean, in_scale, out_mean, out_scale):
        super().__init__()
        self.net = net
        as_t = lambda v: torch.as_tensor(v, dtype=torch.float32).clone()
        self.register_buffer("in_mean", as_t(in_mean))
        self.register_buffer("in_scale", as_t(in_scale))
        self.register_buffer("out_mean", as_t(out_mean))
        self.register_buffer("out_scale", as_t(out_scale))
        if torch.any(self.in_scale <= 0) or torch.any(self.out_scale <= 0):
            raise BiolabError("input and output scales must be positive")

    def standardize(self, onv: torch.Tensor) -> torch.Tensor:
        """Raw ONVs ``(B, F)`` → the network's standardised inputs."""
        if onv.shape[-1] != self.in_mean.shape[0]:
            raise BiolabError(f"input has {onv.shape[-1]} values but the model expects "
                              f"{self.in_mean.shape[0]} (the retina or complex it was trained on)")
        return (onv - self.in_mean) / self.in_scale

    def forward(self, onv: torch.Tensor) -> torch.Tensor:
        """Map raw ONVs ``(B, F)`` float32 to outputs ``(B, out)`` in physical units."""
        return self.net(self.standardize(onv)) * self.out_scale + self.out_mean
