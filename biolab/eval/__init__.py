"""Evaluation: closed-loop foveation of unseen targets, networks against non-learned baselines; the
limb vision DNNs' error table and :class:`LimbVision`, their interface to the control loop (:mod:`biolab.eval.limb`).

>>> from biolab.eval import evaluate
>>> from biolab.train import load_model
>>> summary = evaluate({"left": load_model("runs/left/model.pt")}, out_dir="out/eval")  # doctest: +SKIP
"""

from .baseline import CentroidBaseline, eye_frame_directions
from .foveation import closed_loop, evaluate, markdown, network_policy, plot, renderer_for, summarise
from .limb import LimbEval, LimbVision, evaluate_limb

__all__ = ["CentroidBaseline", "LimbEval", "LimbVision", "closed_loop", "evaluate", "evaluate_limb", "eye_frame_directions", "markdown", "network_policy",
           "plot", "renderer_for", "summarise"]
