"""The paper's vision DNN (Nakada et al. 2018, Fig. 5): a fully connected tapered network.

The paper trained with Keras on Theano, so activation and initialiser names and their constants
follow Keras' definitions (``uniform`` is U(-0.05, 0.05), ``normal`` is N(0, 0.05²), ``hard_sigmoid``
is clip(0.2 x + 0.5, 0, 1)); biases start at zero, as Keras' default.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import torch
from torch import nn

from ..errors import BiolabError

#: Hidden widths of the paper's foveation and limb vision DNNs.
PAPER_HIDDEN: tuple[int, ...] = (1000, 500, 250, 100, 50, 25)


class _HardSigmoid(nn.Module):
    # Keras' piecewise-linear definition, not torch's x/6 + 1/2: the paper's sweep used Keras.
    def forward(self, x):
        return torch.clamp(0.2 * x + 0.5, 0.0, 1.0)


#: Activation name → module factory (the paper's Section 7 list).
ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {
    "linear": nn.Identity,
    "softplus": nn.Softplus,
    "softsign": nn.Softsign,
    "hard_sigmoid": _HardSigmoid,
    "sigmoid": nn.Sigmoid,
    "tanh": nn.Tanh,
    "relu": nn.ReLU,
}


def _fans(w: torch.Tensor) -> tuple[int, int]:
    fan_out, fan_in = w.shape
    return fan_in, fan_out


def _uniform_limit(limit: float):
    return lambda w, g: w.uniform_(-limit, limit, generator=g)


def _scaled_uniform(scale: Callable[[int, int], float]):
    return lambda w, g: w.uniform_(-math.sqrt(scale(*_fans(w))), math.sqrt(scale(*_fans(w))),
                                   generator=g)


def _scaled_normal(scale: Callable[[int, int], float]):
    return lambda w, g: w.normal_(0.0, math.sqrt(scale(*_fans(w))), generator=g)


def _orthogonal(w, g):
    # torch's orthogonal_ draws from the global generator; draw the Gaussian ourselves so the
    # generator (hence the seed) decides the weights, as for every other initialiser.
    a = torch.empty(w.shape[0], w.shape[1]).normal_(generator=g)
    q, r = torch.linalg.qr(a.T if a.shape[0] < a.shape[1] else a)
    q = q * torch.sign(torch.diagonal(r))
    w.copy_(q.T if a.shape[0] < a.shape[1] else q)


#: Initialiser name → ``f(weight, generator)`` filling the weight in place (Section 7 list).
INITIALISERS: dict[str, Callable[[torch.Tensor, torch.Generator], None]] = {
    "uniform": _uniform_limit(0.05),
    "lecun_uniform": _scaled_uniform(lambda fi, fo: 3.0 / fi),
    "normal": lambda w, g: w.normal_(0.0, 0.05, generator=g),
    "orthogonal": _orthogonal,
    "zeros": lambda w, g: w.zero_(),
    "ones": lambda w, g: w.fill_(1.0),
    "he_uniform": _scaled_uniform(lambda fi, fo: 6.0 / fi),
    "he_normal": _scaled_normal(lambda fi, fo: 2.0 / fi),
    "glorot_uniform": _scaled_uniform(lambda fi, fo: 6.0 / (fi + fo)),
    "glorot_normal": _scaled_normal(lambda fi, fo: 2.0 / (fi + fo)),
}


class VisionDNN(nn.Module):
    """A fully connected regression network from an ONV to a small output vector.

    Parameters
    ----------
    in_features
        ONV length: 3 N for an RGB retina of N photoreceptors (10,800 for the paper's 3,600).
    out_features
        2 for foveation (Δθ, Δφ), 3 for limb vision (Δx, Δy, Δz).
    hidden
        Widths of the hidden layers, input side first (default: the paper's 1000-…-25).
    activation
        A key of :data:`ACTIVATIONS`, applied after every hidden layer (the output is linear).
    init
        A key of :data:`INITIALISERS` for the weights; biases start at zero.
    seed
        Seed of the initialisation, so the same seed gives the same weights.
    """

    def __init__(self, in_features: int = 10_800, out_features: int = 2,
                 hidden: Sequence[int] = PAPER_HIDDEN, activation: str = "relu",
                 init: str = "he_normal", seed: int = 0):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise BiolabError(f"unknown activation {activation!r}; choose one of "
                              f"{', '.join(ACTIVATIONS)}")
        if init not in INITIALISERS:
            raise BiolabError(f"unknown initialiser {init!r}; choose one of {', '.join(INITIALISERS)}")
        widths = [int(in_features), *(int(h) for h in hidden), int(out_features)]
        if min(widths) < 1:
            raise BiolabError(f"layer widths must be positive, got {widths}; "
                              "give in_features, hidden and out_features ≥ 1")
        self.config = dict(in_features=widths[0], out_features=widths[-1], hidden=tuple(widths[1:-1]),
                           activation=activation, init=init, seed=int(seed))
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
            layers.append(nn.Linear(a, b))
            if i < len(widths) - 2:
                layers.append(ACTIVATIONS[activation]())
        self.layers = nn.Sequential(*layers)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Draw the weights afresh from the configured initialiser and seed."""
        g = torch.Generator().manual_seed(self.config["seed"])
        fill = INITIALISERS[self.config["init"]]
        with torch.no_grad():
            for m in self.linears:
                fill(m.weight, g)
                m.bias.zero_()

    def forward(self, onv: torch.Tensor) -> torch.Tensor:
        """Map a batch of ONVs ``(B, in_features)`` to outputs ``(B, out_features)``."""
        if onv.shape[-1] != self.config["in_features"]:
            raise BiolabError(f"input has {onv.shape[-1]} values but the network expects "
                              f"{self.config['in_features']}; build it with "
                              f"in_features={onv.shape[-1]}")
        return self.layers(onv)

    @property
    def linears(self) -> list[nn.Linear]:
        """The fully connected layers, input to output (the activations between them left out)."""
        return [m for m in self.layers if isinstance(m, nn.Linear)]

    @property
    def num_parameters(self) -> int:
        """Number of weights and biases."""
        return sum(p.numel() for p in self.parameters())

    def extra_repr(self) -> str:
        c = self.config
        shape = " | ".join(str(w) for w in (c["in_features"], *c["hidden"], c["out_features"]))
        return f"{shape}; {c['activation']}, {c['init']}, {self.num_parameters:,} parameters"


def foveation_dnn(in_features: int = 10_800, **kwargs) -> VisionDNN:
    """The paper's foveation DNN: ONV → (Δθ, Δφ)."""
    return VisionDNN(in_features, 2, **kwargs)


def limb_vision_dnn(in_features: int = 10_800, **kwargs) -> VisionDNN:
    """The paper's limb vision DNN: ONV → (Δx, Δy, Δz) of end effector minus target."""
    return VisionDNN(in_features, 3, **kwargs)
