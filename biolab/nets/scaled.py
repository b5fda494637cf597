"""A network that carries its own input and output scaling, so callers feed raw ONVs.

Training standardises inputs and targets (a fully connected net learns far better on zero-mean,
unit-spread data); the scaling is part of the trained model, stored as buffers beside the weights,
so a loaded model maps ONVs exactly as rendered to outputs in their physical units (degrees for
foveation) and no caller can forget or mismatch it. Two optional, parameter-free stages complete
it:

- a **front** (:mod:`biolab.nets.fronts`) between the ONV and the standardisation, e.g. the
  red-ON opponent channel the cannon's networks see;
- a **knee** ``k`` that compresses the labels the network learns: ``k · asinh(y / k)``, linear
  within about ±k and logarithmic beyond. Under MSE a foveation network otherwise spends its
  capacity on the far periphery, where errors are tens of degrees, and none on the fovea, where
  the last corrective saccades and pursuit need tenths (measured in the body scene, 100k pairs:
  median error within 1° of the fovea 0.21° with k = 2°, against 0.72° with k = 0, same
  network, data and epochs; docs/cannon.md). Errors become roughly relative to the
  eccentricity, as human saccades' are. ``k = 0`` is the plain MSE of the paper.

A model may instead be **bounded**: its outputs pass through a logistic function into (0, 1),
the range of muscle activations (the coordination DNN of :mod:`biolab.train.motor`, whose
objective, unlike an MSE to labels, has no pull back from outside the bounds). A bounded model
may also be **paced**: the last inputs are the muscles' current activations, and the logistic
places each output between the lowest and highest activation its muscle reaches in one time
step (:func:`step_reach`), as the teacher's static optimisation bounds its own solution, so the
network chooses the next activation itself instead of a target that activation dynamics then
approach as fast as they can.
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import BiolabError
from .fronts import make_front


def step_reach(act: torch.Tensor, pace: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """The lowest and highest activations after one time step, from the current ``act``.

    MuJoCo's muscle activation dynamics (:mod:`biolab.control.muscles`), one Euler step with no
    control (lower) and full control (upper): ``τ_act (0.5 + 1.5 a)`` and
    ``τ_deact / (0.5 + 1.5 a)``. ``pace`` is a paced :class:`ScaledNet`'s: ``timestep`` (s),
    ``tau_act`` and ``tau_deact`` (s, one per output muscle).
    """
    tau_act = act.new_tensor(pace["tau_act"])
    tau_deact = act.new_tensor(pace["tau_deact"])
    scale, dt = 0.5 + 1.5 * act, float(pace["timestep"])
    return act - dt * act * scale / tau_deact, act + dt * (1.0 - act) / (tau_act * scale)


def compress(y: torch.Tensor, knee: float) -> torch.Tensor:
    """``knee · asinh(y / knee)``; the identity for ``knee = 0``."""
    return knee * torch.asinh(y / knee) if knee > 0 else y


def expand(z: torch.Tensor, knee) -> torch.Tensor:
    """The inverse of :func:`compress`; ``knee`` a float or a tensor broadcast over ``z`` (0: identity)."""
    knee = torch.as_tensor(knee, dtype=z.dtype)
    safe = torch.where(knee > 0, knee, torch.ones_like(knee))
    return torch.where(knee > 0, safe * torch.sinh(z / safe), z)


class ScaledNet(nn.Module):
    """``expand(out_mean + out_scale · net((front(x) − in_mean) / in_scale), knee)``.

    Parameters
    ----------
    net
        The network on standardised data (e.g. a :class:`~biolab.nets.VisionDNN`).
    in_mean, in_scale
        Per-input offset and spread of the front's output, shape ``(net inputs,)``.
    out_mean, out_scale
        Per-output offset and spread of the compressed labels, shape ``(out_features,)``.
    front
        Name of the input front (:data:`biolab.nets.fronts.FRONTS`; default the raw ONV).
    knee
        Label compression knee in output units (module docstring; 0: none).
    bounded
        Outputs in (0, 1): ``sigmoid(out_mean + out_scale · net(…))`` (module docstring); no knee.
    pace
        A bounded model's activation dynamics (:func:`step_reach`): ``{"timestep": dt, "tau_act":
        [...], "tau_deact": [...]}``, one time constant per output. The last ``out`` inputs are
        then the current activations, and each output lies within its one-step reach.
    """

    def __init__(self, net: nn.Module, in_mean, in_scale, out_mean, out_scale, front: str = "raw",
                 knee: float = 0.0, bounded: bool = False, pace: dict | None = None):
        super().__init__()
        self.net = net
        self.front = make_front(front)
        self.knee = float(knee)
        self.bounded = bool(bounded)
        if not self.knee >= 0:
            raise BiolabError(f"label knee {knee!r} must be >= 0 (0: no compression)")
        if self.bounded and self.knee:
            raise BiolabError("a bounded model has no label knee; give knee=0")
        self.pace = None if pace is None else {"timestep": float(pace["timestep"]),
                                               "tau_act": [float(t) for t in pace["tau_act"]],
                                               "tau_deact": [float(t) for t in pace["tau_deact"]]}
        if self.pace is not None:
            outputs = len(torch.as_tensor(out_mean).reshape(-1))
            if not self.bounded or len(self.pace["tau_act"]) != outputs or len(self.pace["tau_deact"]) != outputs:
                raise BiolabError(f"a paced model is bounded and has one activation time constant per output ({outputs})")
        as_t = lambda v: torch.as_tensor(v, dtype=torch.float32).clone()
        self.register_buffer("in_mean", as_t(in_mean))
        self.register_buffer("in_scale", as_t(in_scale))
        self.register_buffer("out_mean", as_t(out_mean))
        self.register_buffer("out_scale", as_t(out_scale))
        if torch.any(self.in_scale <= 0) or torch.any(self.out_scale <= 0):
            raise BiolabError("input and output scales must be positive")

    def standardize(self, onv: torch.Tensor) -> torch.Tensor:
        """Raw ONVs ``(B, F)`` → the network's standardised inputs."""
        width = self.front.out_features(onv.shape[-1])
        if width != self.in_mean.shape[0]:
            raise BiolabError(f"input has {onv.shape[-1]} values but the model expects "
                              f"{self.in_mean.shape[0]} after its {self.front.name!r} front (the retina "
                              "or complex it was trained on)")
        return (self.front(onv) - self.in_mean) / self.in_scale

    def encode(self, y: torch.Tensor) -> torch.Tensor:
        """Labels in physical units → the network's training targets (compressed, standardised)."""
        if self.pace is not None:
            raise BiolabError("a paced model's output range depends on its inputs: train it on an objective, "
                              "not on encoded labels")
        if self.bounded:
            return (torch.logit(y, eps=1e-6) - self.out_mean) / self.out_scale
        return (compress(y, self.knee) - self.out_mean) / self.out_scale

    def decode(self, z: torch.Tensor, onv: torch.Tensor | None = None) -> torch.Tensor:
        """The network's outputs → physical units (the inverse of :meth:`encode`); a paced model
        needs the raw inputs ``onv`` too (their last values are the current activations)."""
        if self.pace is not None:
            lower, upper = step_reach(onv[..., -z.shape[-1]:], self.pace)
            return lower + (upper - lower) * torch.sigmoid(z * self.out_scale + self.out_mean)
        if self.bounded:
            return torch.sigmoid(z * self.out_scale + self.out_mean)
        return expand(z * self.out_scale + self.out_mean, self.knee)

    def forward(self, onv: torch.Tensor) -> torch.Tensor:
        """Map raw ONVs ``(B, F)`` float32 to outputs ``(B, out)`` in physical units."""
        return self.decode(self.net(self.standardize(onv)), onv)

    @property
    def scaling(self) -> dict:
        """The parameter-free stages, as stored in a model file."""
        scaling = {"front": self.front.name, "knee": self.knee, "bounded": self.bounded}
        return scaling if self.pace is None else {**scaling, "pace": self.pace}

    @property
    def digest(self) -> str:
        """16 hex digits of SHA-256 over the weights and scaling (names, shapes, float32 values):
        the same for copies of a model file, different for any other training (a reflex records
        its voluntary DNN's, :class:`~biolab.control.NetworkPolicy` checks the pair)."""
        import hashlib

        h = hashlib.sha256()
        for name, tensor in sorted(self.state_dict().items()):
            t = tensor.detach().cpu().float().contiguous()
            h.update(f"{name}{tuple(t.shape)}".encode())
            h.update(t.numpy().tobytes())
        return h.hexdigest()[:16]
