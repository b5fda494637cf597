"""The motor DNNs of a neuromuscular complex (Nakada et al. 2018, DNNs 11-20): voluntary and reflex.

The vision paper (``/work/shared/paper``) defers the motor networks to its companion (Nakada, Zhou,
Chen, Weiss & Terzopoulos 2018, "Deep learning of biomimetic sensorimotor control for
biomechanical human animation", ACM TOG 37(4)), which is not in the lab's references. Its
networks are fully connected like the vision DNNs; the sizes used here are that paper's as we
read it (not verified against the text, hence named constants): the voluntary DNN has 6 hidden
layers of 300 units and maps the target discrepancy and the complex's state to activation
changes; the reflex DNN has 4 hidden layers of 100 units and maps muscle strain and strain-rate
deviations to activation adjustments. Inputs and outputs here are this lab's
(:mod:`biolab.control.features`): the companion's arm has 29 muscles, myo_sim's 63; its leg 39,
myo_sim's 40.

Both are :class:`~biolab.nets.VisionDNN` instances (the same fully connected module; only the
sizes differ), so they train, save and load with the vision DNNs' machinery; wrapped in a
:class:`~biolab.nets.ScaledNet` they take raw inputs and return ``Δa`` in activation units.
"""

from __future__ import annotations

from .vision import VisionDNN

#: Hidden widths of the voluntary and reflex motor DNNs (module docstring).
VOLUNTARY_HIDDEN: tuple[int, ...] = (300,) * 6
REFLEX_HIDDEN: tuple[int, ...] = (100,) * 4


def voluntary_dnn(in_features: int, muscles: int, **kwargs) -> VisionDNN:
    """The voluntary motor DNN: discrepancy + proprioception (``in_features``) → ``Δa`` per muscle."""
    return VisionDNN(in_features, muscles, **{"hidden": VOLUNTARY_HIDDEN, **kwargs})


def reflex_dnn(muscles: int, **kwargs) -> VisionDNN:
    """The reflex motor DNN: strain and strain-rate deviations (2 per muscle) → ``Δa`` per muscle."""
    return VisionDNN(2 * muscles, muscles, **{"hidden": REFLEX_HIDDEN, **kwargs})
