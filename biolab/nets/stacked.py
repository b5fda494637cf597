"""Many vision DNNs of one architecture evaluated together: one batched matmul per layer.

The virtual human runs 10 vision DNNs per control step (2 foveation, 8 limb vision; each on its
eye's ONV). Evaluated one by one that is 70 small matrix-vector products; stacked, each layer is one
``baddbmm`` over the 10 networks, which is what :class:`VisionStack` does. Outputs narrower than
the widest (foveation's 2 beside limb vision's 3) are zero-padded in the last layer and cut off on
return, so each network's result equals its own forward pass.

At batch 1 a step is bound by memory, not arithmetic: every weight is read once, and the
10,800-wide first layers hold 94% of them (437 MiB in float32, more than DRAM delivers in 5 ms
on two cores). :class:`QuantizedVisionStack` stores those first layers in int8 (a quarter of the
bytes), with each network's input scaling folded into them so that the networks of an eye
behind one front share one matrix product (the cannon's: the foveation networks behind the
red-ON front, the limb vision networks behind theirs); the small later layers stay float32.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from ..errors import BiolabError
from .fronts import make_front
from .scaled import ScaledNet, expand
from .vision import ACTIVATIONS, VisionDNN


def _nets(models: Sequence[nn.Module], who: str, same_input: bool = True) -> list[VisionDNN]:
    """The models' VisionDNNs, refused in one line unless they can be stacked: the same hidden
    widths and activation, and (``same_input``) the same input size and front."""
    nets = [m.net if isinstance(m, ScaledNet) else m for m in models]
    if not nets or not all(isinstance(n, VisionDNN) for n in nets):
        raise BiolabError(f"{who} needs a non-empty list of VisionDNN or ScaledNet models")
    key = lambda n: (tuple(n.config["hidden"]), n.config["activation"])  # noqa: E731
    if len({key(n) for n in nets}) != 1:
        raise BiolabError(f"{who} needs networks with the same hidden widths and activation, got "
                          f"{sorted({key(n) for n in nets})}")
    scaled = [isinstance(m, ScaledNet) for m in models]
    if any(scaled) and not all(scaled):
        raise BiolabError(f"{who} needs all models scaled (ScaledNet) or none")
    if same_input and len({n.config["in_features"] for n in nets}) != 1:
        raise BiolabError(f"{who} needs networks with the same input size, got "
                          f"{sorted({n.config['in_features'] for n in nets})}")
    if same_input and all(scaled) and len({m.front.name for m in models}) != 1:
        raise BiolabError(f"{who} needs networks with the same input front, got "
                          f"{sorted({m.front.name for m in models})}; QuantizedVisionStack takes mixed fronts")
    return nets


def _stack_layers(nets, width: int, dtype, first: int = 0) -> tuple[nn.ParameterList, nn.ParameterList]:
    """Layers ``first…`` of ``nets`` as stacked ``(M, in, out)`` weights and ``(M, 1, out)`` biases."""
    linears = [n.linears for n in nets]
    ws, bs = [], []
    for depth in range(first, len(linears[0])):
        w = [ls[depth].weight.detach() for ls in linears]
        b = [ls[depth].bias.detach() for ls in linears]
        if depth == len(linears[0]) - 1:          # pad the output layer to the widest
            w = [torch.cat([x, x.new_zeros(width - len(x), x.shape[1])]) for x in w]
            b = [torch.cat([x, x.new_zeros(width - len(x))]) for x in b]
        ws.append(nn.Parameter(torch.stack(w).transpose(1, 2).contiguous().to(dtype), requires_grad=False))
        bs.append(nn.Parameter(torch.stack(b).unsqueeze(1).to(dtype), requires_grad=False))
    return nn.ParameterList(ws), nn.ParameterList(bs)


class _Stacked(nn.Module):
    """What both stacks share: the stacked layers after the first, and the output scaling."""

    def __init__(self, models, nets, dtype, first: int):
        super().__init__()
        self.outputs = [n.config["out_features"] for n in nets]
        width = max(self.outputs)
        self.weights, self.biases = _stack_layers(nets, width, dtype, first)
        self.activation = ACTIVATIONS[nets[0].config["activation"]]()
        self.scaled = isinstance(models[0], ScaledNet)
        if any(getattr(m, "bounded", False) for m in models):
            raise BiolabError("stacks hold vision DNNs; a bounded (coordination) model cannot be stacked")
        if self.scaled:
            pad = lambda t, v: torch.cat([t, t.new_full((width - len(t),), v)])
            self.register_buffer("out_mean", torch.stack([pad(m.out_mean, 0.0) for m in models]).unsqueeze(1))
            self.register_buffer("out_scale", torch.stack([pad(m.out_scale, 1.0) for m in models]).unsqueeze(1))
            self.register_buffer("knee", torch.tensor([m.knee for m in models]).view(-1, 1, 1))

    def _rest(self, x: torch.Tensor, activate_first: bool) -> list[torch.Tensor]:
        """Run the stacked layers on ``x`` ``(M, B, ·)`` and unscale: the list of M outputs."""
        if activate_first:
            x = self.activation(x)
        x = x.to(self.weights[0].dtype) if len(self.weights) else x
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w)
            if i < last:
                x = self.activation(x)
        x = x.float()
        if self.scaled:
            x = expand(x * self.out_scale + self.out_mean, self.knee)
        return [x[m, :, :k] for m, k in enumerate(self.outputs)]


class VisionStack(_Stacked):
    """Stacked weights of networks that share input size, hidden widths and activation.

    Parameters
    ----------
    models
        :class:`~biolab.nets.ScaledNet` (trained, with scaling) or bare
        :class:`~biolab.nets.VisionDNN` modules.
    dtype
        Storage and compute type of the stacked weights (``torch.bfloat16`` halves the memory
        traffic that bounds a batch-1 step).
    """

    def __init__(self, models: Sequence[nn.Module], dtype: torch.dtype = torch.float32):
        nets = _nets(models, "VisionStack")
        super().__init__(models, nets, dtype, first=0)
        self.front = make_front(models[0].front.name if self.scaled else "raw")
        if self.scaled:
            self.register_buffer("in_mean", torch.stack([m.in_mean for m in models]).unsqueeze(1))
            self.register_buffer("in_scale", torch.stack([m.in_scale for m in models]).unsqueeze(1))

    @torch.no_grad()
    def forward(self, onvs: torch.Tensor) -> list[torch.Tensor]:
        """``onvs`` ``(M, B, F)``, one raw batch per network → list of M outputs ``(B, out_m)``."""
        if onvs.dim() != 3 or onvs.shape[0] != len(self.outputs):
            raise BiolabError(f"VisionStack expects ONVs shaped ({len(self.outputs)}, B, F), got "
                              f"{tuple(onvs.shape)}")
        x = self.front(onvs)
        x = x if not self.scaled else (x - self.in_mean) / self.in_scale
        return self._rest(x, activate_first=False)


class QuantizedVisionStack(_Stacked):
    """:class:`VisionStack` with int8 first layers shared per input: the fast batch-1 control step.

    The networks that read the same input through the same front (a *group*: e.g. an eye's
    networks behind the red-ON front) share one centring ``μ̄`` (the mean of their input means),
    subtracted before the product so that the rounding errors scale with the input's deviations
    rather than its level; each network's own standardisation is folded into its first layer
    (``W' = W / s``, ``b' = b − W' (μ − μ̄)``, exact in float64); the first layers of a group are
    concatenated into one matrix, stored in int8 with one scale per output unit (symmetric
    round-to-nearest, ``scale = max |W'_row| / 127``). The product runs in bfloat16 on int8
    weights (``torch._weight_int8pack_mm``), bias and the later layers in float32. Networks of
    different fronts and input sizes stack together (one product per group); the later layers
    need the same widths. The quantisation error is measured, not assumed:
    ``benchmarks/bench_inference.py`` reports it against the float stack.

    Parameters
    ----------
    models
        :class:`~biolab.nets.ScaledNet` or bare :class:`~biolab.nets.VisionDNN` modules.
    inputs
        For each network, the index of the input it reads (e.g. its eye: 0 left, 1 right).
    """

    def __init__(self, models: Sequence[nn.Module], inputs: Sequence[int]):
        nets = _nets(models, "QuantizedVisionStack", same_input=False)
        inputs = [int(i) for i in inputs]
        if len(inputs) != len(nets) or min(inputs) < 0:
            raise BiolabError(f"QuantizedVisionStack: give one input index >= 0 per network "
                              f"({len(nets)}), got {inputs}")
        self.num_inputs = max(inputs) + 1
        if sorted(set(inputs)) != list(range(self.num_inputs)):
            raise BiolabError(f"QuantizedVisionStack: inputs {inputs} leave an input index unused")
        super().__init__(models, nets, torch.float32, first=1)
        fronts = [m.front.name if self.scaled else "raw" for m in models]
        #: (input index, front name) of each group, in order; the networks of each group
        self.group_keys = list(dict.fromkeys(zip(inputs, fronts)))
        self.groups = [[m for m in range(len(nets)) if (inputs[m], fronts[m]) == key] for key in self.group_keys]
        self.fronts = nn.ModuleDict({name: make_front(name) for name in dict.fromkeys(fronts)})
        order = [m for g in self.groups for m in g]
        self.register_buffer("order", torch.tensor([order.index(m) for m in range(len(nets))]))
        self.k_pads = []
        for k, group in enumerate(self.groups):
            features = nets[group[0]].config["in_features"]
            if any(nets[m].config["in_features"] != features for m in group):
                raise BiolabError(f"QuantizedVisionStack: networks reading input {self.group_keys[k][0]} through "
                                  f"the {self.group_keys[k][1]} front need one input size")
            # the int8 kernel reads the reduction axis in blocks of 16: zero columns fill the last
            self.k_pads.append(-features % 16)
            centre = (torch.stack([models[m].in_mean for m in group]).double().mean(0) if self.scaled
                      else torch.zeros(features, dtype=torch.float64))
            w, b = zip(*(self._folded(models[m], nets[m], centre) for m in group))
            w, b = torch.cat(w), torch.cat(b)
            w = nn.functional.pad(w, (0, self.k_pads[k]))
            scale = (w.abs().amax(dim=1) / 127.0).clamp(min=1e-30)
            self.register_buffer(f"q{k}", torch.round(w / scale[:, None]).to(torch.int8).contiguous())
            self.register_buffer(f"s{k}", scale.to(torch.bfloat16))
            self.register_buffer(f"b{k}", b.float())
            self.register_buffer(f"c{k}", nn.functional.pad(centre.float(), (0, self.k_pads[k])))

    def _folded(self, model, net, centre) -> tuple[torch.Tensor, torch.Tensor]:
        layer = net.linears[0]
        w, b = layer.weight.detach().double(), layer.bias.detach().double()
        if self.scaled:
            w = w / model.in_scale.double()[None, :]
            b = b - w @ (model.in_mean.double() - centre)
        if len(self.weights) == 0:     # a network without hidden layers: pad to the widest output
            pad = max(self.outputs) - len(b)
            w, b = torch.cat([w, w.new_zeros(pad, w.shape[1])]), torch.cat([b, b.new_zeros(pad)])
        return w, b

    @torch.no_grad()
    def forward(self, inputs: torch.Tensor) -> list[torch.Tensor]:
        """``inputs`` ``(E, B, F)``, one raw batch per input → list of the M networks' outputs."""
        if inputs.dim() != 3 or inputs.shape[0] != self.num_inputs:
            raise BiolabError(f"QuantizedVisionStack expects inputs shaped ({self.num_inputs}, B, F), got "
                              f"{tuple(inputs.shape)}")
        seen = {}
        first = []
        for k, (e, front) in enumerate(self.group_keys):
            if (e, front) not in seen:
                seen[(e, front)] = self.fronts[front](inputs[e])
            x = nn.functional.pad(seen[(e, front)], (0, self.k_pads[k]))
            first.append(torch._weight_int8pack_mm((x - getattr(self, f"c{k}")).to(torch.bfloat16),
                                                   getattr(self, f"q{k}"), getattr(self, f"s{k}")).float()
                         + getattr(self, f"b{k}"))
        b = inputs.shape[1]
        x = torch.cat(first, dim=1).view(b, len(self.outputs), -1).transpose(0, 1)[self.order]
        return self._rest(x, activate_first=len(self.weights) > 0)
