"""Training defaults, in one place, and the reading of the paper's Adam hyperparameters.

The paper (footnote 5) trains with MSE and Adam, "learning rate η = 10⁻⁶, step size α = 10⁻³,
β₁ = 0.9, β₂ = 0.999". Adam has one step size; two readings of the two numbers:

- **A, "η is Adam's step size"**: ``lr = 1e-6``; α = 1e-3 is only Kingma & Ba's default quoted. The
  Section 7 sweep supports this: it varies "the learning rate" 10⁻¹…10⁻¹¹, finds 10⁻⁶ best, and
  rates below 10⁻⁸ never converge, which is what a tiny step size does and a decay would not.
- **B, Keras**: the paper's Keras/Theano code would read ``Adam(lr=α=1e-3, decay=η=1e-6)``, Keras'
  inverse-time decay of the step size per update, ``lr_t = α / (1 + η t)``.

The lab's default is **B** (``lr = 1e-3``, ``lr_decay = 1e-6``); the Section 7 learning-rate sweep
(``biolab experiments --sweep learning_rate``) trains reading A's whole list 10⁻¹…10⁻¹¹ and
reading B side by side, so the choice is measured, not asserted (docs/section7.md).

The paper gives no batch size; it reports under 10 s per epoch of 0.9M pairs on a Titan X, i.e.
≥ 90,000 samples/s, which only batches of hundreds reach, so the default is 256.
"""

from __future__ import annotations

#: Defaults of :func:`biolab.train.fit`.
DEFAULTS = dict(
    epochs=200,          # an upper bound: early stopping ends runs (the paper's took 80 epochs)
    batch=256,
    lr=1e-3,             # reading B: Adam's step size α
    lr_decay=1e-6,       # reading B: η as Keras' per-update inverse-time decay
    betas=(0.9, 0.999),
    eps=1e-8,
    patience=10,         # the paper: "negligible improvement for 10 successive epochs"
    min_delta=1e-3,      # "negligible": less than 0.1% below the best validation MSE so far
    val_fraction=0.1,    # the paper's 0.1M of 1M
    buffer_chunks=4,     # decoded chunks shuffled together: the memory bound
    seed=0,
)

#: ``biolab train TASK --recipe NAME``: keyword arguments of :func:`biolab.train.fit` over its
#: defaults (:data:`DEFAULTS`, which are the paper's: reading B, plain MSE, early stopping). ``fit``
#: itself keeps the paper's defaults, so the API and the Section 7 sweeps reproduce the paper; the
#: command line trains each task with its measured recipe unless ``--recipe paper`` is given.
#: ``lab`` is the foveation recipe that meets the foveation bar (median <= 0.5 deg after 3 saccades,
#: docs/foveation_eval.md): a 2 deg label knee (the validation MSE then weighs the fovea, where the
#: closed loop converges, instead of the far periphery's errors of tens of degrees), a smaller step
#: size with a faster inverse-time decay, and 12 epochs (on 300k pairs the best epoch was 10; the
#: paper's plain MSE, on the same pairs, reached 1.00 deg).
RECIPES = {"paper": {}, "lab": {"lr": 3e-4, "lr_decay": 1e-4, "label_knee": 2.0, "epochs": 12}}
#: The recipes each vision task's command offers, its default first. Limb vision labels are
#: metres, where a knee of degrees means nothing, so it trains the paper's way.
TASK_RECIPES = {"foveation": ("lab", "paper"), "limb": ("paper",)}

#: The paper's Section 7 sweeps (:mod:`biolab.train.sweeps`) and the scales they run at.
SWEEP_NAMES = ("shape", "depth", "width", "learning_rate", "initialisation", "activation")
SCALE_NAMES = ("tiny", "reduced", "full")

#: Step-size schedules: Keras' inverse-time decay (``lr / (1 + lr_decay · t)``, the paper's
#: reading) or a cosine from ``lr`` to 0 over the configured epochs (Loshchilov & Hutter 2017;
#: ``lr_decay`` unused), which the coordination DNN's prototypes trained with.
LR_SCHEDULES = ("inverse_time", "cosine")

#: Options of a motor coordination DNN (:func:`biolab.train.motor.coordination_options`) and their
#: defaults: ``paced`` (outputs within one step of activation dynamics, :mod:`biolab.train.motor`)
#: ``task_weight``, the weight ``β`` of the effector's share of the residual in its objective
#: (:meth:`biolab.train.MotorData.static_objective`), and ``loss``, what each sample contributes:
#: its objective relative to the tone's, or the logarithm of that (one of :data:`COORDINATION_LOSSES`,
#: :mod:`biolab.train.motor` says why).
COORDINATION_DEFAULTS = {"paced": False, "task_weight": 0.0, "loss": "log"}
COORDINATION_LOSSES = ("relative", "log")
#: What runs recorded before a coordination option existed had: the relative loss.
_RECORDED_BEFORE = {**COORDINATION_DEFAULTS, "loss": "relative"}


def recorded_options(options: dict | None) -> dict | None:
    """A run's recorded coordination options completed with what runs had before an option
    existed (the loss was the relative objective before ``loss``); ``None`` stays ``None``."""
    return None if options is None else {**_RECORDED_BEFORE, **options}
