"""The paper's Section 7 sweeps (its exact lists) and the scales the lab runs them at.

Every sweep varies one thing around the paper's network (6 hidden layers 1000-500-250-100-50-25,
ReLU, He normal). The paper's learning-rate list is 10⁻¹…10⁻¹¹ (reading A of
:mod:`biolab.train.config`); the lab adds reading B (α = 10⁻³ with decay η = 10⁻⁶), the lab's
default, which the other sweeps use.

Scales (:data:`SCALES`):

- ``full``: the paper's networks on the dataset as given (10,800 inputs), up to 200 epochs, early
  stopping after 10 epochs without non-negligible improvement.
- ``reduced``: each retina pooled 2 rings × 6 photoreceptors per ring (300 receptive fields, 900
  inputs; :mod:`biolab.train.study_data`), hidden widths divided by 10 (rounded up, at least 2),
  the first 8,192 pairs, at most 20 epochs, batch 128. Runs the whole study on 2 cores in under
  an hour (docs/section7.md).
- ``tiny``: pooled 8 × 18 (25 fields, 75 inputs), widths ÷ 100, 512 pairs, 3 epochs: for tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import BiolabError
from ..nets import PAPER_HIDDEN
from .config import DEFAULTS, SWEEP_NAMES

SHAPES = [(100, 200), (200, 100), (300, 200, 100), (100, 200, 300), (500, 250, 100, 50, 25),
          (25, 50, 100, 250, 500), (100, 250, 500, 250, 100), (500, 250, 100, 250, 500),
          (10000, 10000), (20000, 10000), (10000, 20000)]
DEPTHS = [(200, 100), (300, 200, 100), (400, 300, 200, 100), (500, 250, 100, 50, 25), PAPER_HIDDEN,
          (1800,) + PAPER_HIDDEN, (3000, 1800) + PAPER_HIDDEN, (4500, 3000, 1800) + PAPER_HIDDEN,
          (680, 550, 430, 320, 230, 150, 80, 40, 20, 10)]
WIDTHS = [(100, 100), (1000, 1000), (10000, 10000), (200, 100), (2000, 1000), (20000, 10000),
          (100, 200), (1000, 2000), (10000, 20000)]
LEARNING_RATES = [10.0 ** -n for n in range(1, 12)]
INITIALISATIONS = ["uniform", "lecun_uniform", "normal", "orthogonal", "zeros", "ones", "he_uniform",
                   "he_normal", "glorot_uniform", "glorot_normal"]
ACTIVATION_LIST = ["linear", "softplus", "softsign", "hard_sigmoid", "sigmoid", "tanh", "relu"]


@dataclass(frozen=True)
class Run:
    """One configuration of a sweep: the paper's number and label, network and Adam settings."""

    number: int
    label: str
    hidden: tuple[int, ...] = PAPER_HIDDEN
    activation: str = "relu"
    init: str = "he_normal"
    lr: float = DEFAULTS["lr"]
    lr_decay: float = DEFAULTS["lr_decay"]

    @property
    def is_paper_network(self) -> bool:
        return (self.hidden == PAPER_HIDDEN and self.activation == "relu" and self.init == "he_normal"
                and self.lr == DEFAULTS["lr"] and self.lr_decay == DEFAULTS["lr_decay"])


def _shape_label(hidden) -> str:
    return "-".join(str(h) for h in hidden)


def sweep_runs(name: str) -> list[Run]:
    """The configurations of sweep ``name`` (a key of :data:`SWEEPS`), numbered as in the paper."""
    if name == "shape":
        return [Run(i, _shape_label(h), hidden=h) for i, h in enumerate(SHAPES, 1)]
    if name == "depth":
        return [Run(i, _shape_label(h), hidden=h) for i, h in enumerate(DEPTHS, 1)]
    if name == "width":
        return [Run(i, _shape_label(h), hidden=h) for i, h in enumerate(WIDTHS, 1)]
    if name == "learning_rate":
        return ([Run(i, f"1e-{i}", lr=lr, lr_decay=0.0) for i, lr in enumerate(LEARNING_RATES, 1)]
                + [Run(12, "B: 1e-3, decay 1e-6")])
    if name == "initialisation":
        return [Run(i, n, init=n) for i, n in enumerate(INITIALISATIONS, 1)]
    if name == "activation":
        return [Run(i, n, activation=n) for i, n in enumerate(ACTIVATION_LIST, 1)]
    raise BiolabError(f"unknown sweep {name!r}; choose one of {', '.join(SWEEPS)} or all")


SWEEPS = SWEEP_NAMES


@dataclass(frozen=True)
class Scale:
    """How a scale shrinks the study (see the module docstring)."""

    name: str
    pool: tuple[int, int] | None      # (rings, photoreceptors per ring) per receptive field
    width_divisor: int
    pairs: int | None
    epochs: int
    batch: int
    patience: int = DEFAULTS["patience"]
    notes: str = field(default="", compare=False)

    def widths(self, hidden) -> list[int]:
        """Hidden widths at this scale: ÷ divisor, rounded up, at least 2."""
        return [max(2, math.ceil(h / self.width_divisor)) for h in hidden]


SCALES = {  # keyed as config.SCALE_NAMES
    "full": Scale("full", None, 1, None, DEFAULTS["epochs"], DEFAULTS["batch"]),
    "reduced": Scale("reduced", (2, 6), 10, 8192, 20, 128),
    "tiny": Scale("tiny", (8, 18), 100, 512, 3, 64),
}


def get_scale(name: str) -> Scale:
    if name not in SCALES:
        raise BiolabError(f"unknown scale {name!r}; choose one of {', '.join(SCALES)}")
    return SCALES[name]
