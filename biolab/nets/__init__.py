"""Deep networks of the lab: the paper's fully connected vision DNNs and motor DNNs.

>>> from biolab.nets import foveation_dnn
>>> net = foveation_dnn()                    # 10,800 → 1000-500-250-100-50-25 → 2, ReLU, He normal
>>> net.num_parameters
11458227
"""

from .motor import REFLEX_HIDDEN, VOLUNTARY_HIDDEN, reflex_dnn, voluntary_dnn
from .scaled import ScaledNet, step_reach
from .stacked import QuantizedVisionStack, VisionStack
from .vision import (ACTIVATIONS, INITIALISERS, PAPER_HIDDEN, VisionDNN, foveation_dnn,
                     limb_vision_dnn)

__all__ = ["ACTIVATIONS", "INITIALISERS", "PAPER_HIDDEN", "QuantizedVisionStack", "REFLEX_HIDDEN", "ScaledNet", "step_reach",
           "VOLUNTARY_HIDDEN", "VisionDNN", "VisionStack", "foveation_dnn", "limb_vision_dnn", "reflex_dnn",
           "voluntary_dnn"]
