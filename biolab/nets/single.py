"""A trained network as a function of one sample: the motor DNNs of a control loop.

The motor DNNs run on one state vector at a time, every few milliseconds of simulated time (the
cannon loop's neck and limbs at 100 Hz each, voluntary and reflex). Through torch a call of the
neck's voluntary DNN (51 → 300 × 6 → 72) cost about 440 µs on this lab's CPU, most of it module
dispatch and the scaling's small tensor operations around 0.1 ms of arithmetic; the same
layers as numpy arrays cost a quarter of that (``benchmarks/bench_inference.py``, "motor DNNs").

:class:`NumpyNet` holds a :class:`~biolab.nets.ScaledNet`'s layers as float32 arrays and computes
what its ``forward`` does, in the same order and precision: standardise, the fully connected
layers with ReLU between them, unscale, then the logistic of a bounded model or the inverse of a
label knee. It takes the models the lab trains for motor control (raw front, ReLU, no pacing);
:func:`single_sample` gives it where it applies and the torch module otherwise, so callers need
not know which.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..errors import BiolabError


class NumpyNet:
    """A :class:`~biolab.nets.ScaledNet` evaluated in numpy on one input vector.

    Parameters
    ----------
    model
        A trained ScaledNet whose network is a :class:`~biolab.nets.VisionDNN` with ReLU
        activations, raw front and no pacing (:meth:`supports`). Its weights are copied: a
        later change to the module does not reach this function.

    Examples
    --------
    >>> f = NumpyNet(load_model("models/motor/neck/voluntary/model.pt"))
    >>> f(state)          # (51,) → (72,) float64 activations, as model(state[None])[0]
    """

    def __init__(self, model):
        if not self.supports(model):
            raise BiolabError("NumpyNet takes a trained ScaledNet of fully connected ReLU layers with the raw "
                              "front and no pacing; evaluate other models with the torch module")
        as_np = lambda t: t.detach().cpu().float().numpy().copy()   # noqa: E731
        linears = model.net.linears
        self.weights = [as_np(lin.weight) for lin in linears]
        self.biases = [as_np(lin.bias) for lin in linears]
        self.in_mean, self.in_scale = as_np(model.in_mean), as_np(model.in_scale)
        self.out_mean, self.out_scale = as_np(model.out_mean), as_np(model.out_scale)
        self.bounded, self.knee = bool(model.bounded), float(model.knee)
        self.in_features, self.out_features = self.weights[0].shape[1], self.weights[-1].shape[0]

    @staticmethod
    def supports(model) -> bool:
        """Whether ``model`` is a ScaledNet this class computes exactly (class docstring)."""
        from .scaled import ScaledNet
        from .vision import VisionDNN

        return (isinstance(model, ScaledNet) and isinstance(model.net, VisionDNN)
                and model.net.config["activation"] == "relu" and model.front.name == "raw" and model.pace is None)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The model's output (out,) float64 for one input ``x`` (in,)."""
        x = np.asarray(x, dtype=np.float32)
        if x.shape != (self.in_features,):
            raise BiolabError(f"input has shape {x.shape} but the network takes one vector of {self.in_features} values")
        x = (x - self.in_mean) / self.in_scale
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = w @ x + b
            if i < last:
                np.maximum(x, 0.0, out=x)
        z = (x * self.out_scale + self.out_mean).astype(np.float64)
        if self.bounded:
            return 0.5 + 0.5 * np.tanh(0.5 * z)      # the logistic, without overflow far out
        return self.knee * np.sinh(z / self.knee) if self.knee > 0 else z

    def __repr__(self) -> str:
        widths = [self.in_features, *(w.shape[0] for w in self.weights)]
        return f"NumpyNet({' → '.join(map(str, widths))}{', bounded' if self.bounded else ''})"


def single_sample(model) -> Callable[[np.ndarray], np.ndarray]:
    """``model`` as a function of one input vector (in,) → output (out,) float64: a
    :class:`NumpyNet` where it :meth:`~NumpyNet.supports` the model, else the torch module
    (no gradients, float32 in, as a batch of one)."""
    if NumpyNet.supports(model):
        return NumpyNet(model)
    import torch

    def run(x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return model(torch.from_numpy(np.asarray(x, dtype=np.float32))[None])[0].double().numpy()

    return run
