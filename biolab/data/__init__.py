"""Training data: the foveation dataset (targets, batched synthesis, the zarr store, Ray sharding)
the motor DNNs' teacher reaches (:mod:`biolab.data.motor`) and the limb vision DNNs' samples of the
live body scene (:mod:`biolab.data.limb`).

>>> from biolab.data import synthesize, SynthConfig
>>> synthesize("data/fov", n=1024, cfg=SynthConfig(seed=0, spp=4))     # resumable; see store
"""

from .foveation import SynthConfig, make_chunk, synthesize
from .limb import LimbSynthConfig, synthesize_limb
from .motor import MotorSynthConfig, synthesize_motor
from .store import FORMAT, open_dataset
from .synthesis import PairRenderer
from .targets import EVAL_RANGES, TargetRanges, angular_error_deg, labels, sample_targets

__all__ = ["EVAL_RANGES", "FORMAT", "LimbSynthConfig", "MotorSynthConfig", "PairRenderer", "SynthConfig", "TargetRanges", "angular_error_deg",
           "labels", "make_chunk", "open_dataset", "sample_targets", "synthesize", "synthesize_limb",
           "synthesize_motor"]
