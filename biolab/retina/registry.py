"""The registry of retina layouts and :func:`make_layout`, the one way to build a layout.

A layout plugin is a function that returns photoreceptor positions on the flattened retina
(mm, see :mod:`biolab.retina.layout`). It may take any keyword parameters with defaults, plus
two the lab supplies when the function asks for them by name:

``rng``
    a :class:`numpy.random.Generator` seeded from ``(seed, eye)``, so the left and right retinas
    of one seed differ and the same seed always gives the same layout;
``radius_mm``
    the radius of the eye's sphere.

It returns an (N, 2) array, or a dict with ``xy`` and optionally ``classes`` (codes into
:data:`~biolab.retina.layout.CLASSES`) and ``rings``. Example,
in a notebook::

    import numpy as np, biolab

    @biolab.register_layout("ring")
    def ring(n: int = 360, ecc_deg: float = 10.0, radius_mm: float = 12.0):
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        r = radius_mm * np.radians(ecc_deg)
        return r * np.stack([np.cos(a), np.sin(a)], axis=1)

    biolab.make_layout("ring", n=90)
"""

from __future__ import annotations

import numpy as np

from ..errors import BiolabError, check_range
from ..registry import Registry
from .layout import RetinaLayout

layouts = Registry("layouts", "layout", supplied=("rng", "radius_mm"))

#: Eye names and the index that, with the seed, seeds each retina's generator.
EYES = {"left": 0, "right": 1}


def register_layout(name: str, factory=None, *, overwrite: bool = False):
    """Register a layout function under ``name`` (decorator or direct call)."""
    return layouts.register(name, factory, overwrite=overwrite)


def available_layouts() -> list[str]:
    """Names of all registered layouts, built-in and third-party."""
    return layouts.names()


def layout_rng(seed: int, eye: str) -> np.random.Generator:
    """The generator a layout draws from for ``seed`` and ``eye``."""
    return np.random.default_rng([seed, EYES[eye]])


def make_layout(name: str = "noisy_log_polar", *, seed: int = 0, eye: str = "left",
                radius_mm: float = 12.0, **params) -> RetinaLayout:
    """Build the layout ``name`` with its parameters.

    Parameters
    ----------
    name:
        A registered layout (:func:`available_layouts`).
    seed:
        Seed of the layout's random generator (noise, class assignment), in [0, 2**63).
    eye:
        ``"left"`` or ``"right"``; with the seed it selects the generator, so the two retinas of
        one seed differ.
    radius_mm:
        Radius of the eye's sphere, mm.
    **params:
        The layout's own parameters (see ``biolab layout --help`` or the layout's docstring).

    Returns
    -------
    RetinaLayout
    """
    factory = layouts.get(name)
    layouts.check_parameters(name, params)
    seed = check_range(f"layout {name!r}", "seed", seed, 0, 2**63 - 1, integer=True)
    radius_mm = check_range(f"layout {name!r}", "radius_mm", radius_mm, 1.0, 50.0)
    if eye not in EYES:
        raise BiolabError(f"eye={eye!r} is not an eye; allowed: {', '.join(EYES)}")
    names = _signature_names(factory)
    extra = {"rng": layout_rng(seed, eye)} if "rng" in names else {}
    if "radius_mm" in names:
        extra["radius_mm"] = radius_mm
    out = factory(**params, **extra)
    if isinstance(out, RetinaLayout):
        return out
    parts = out if isinstance(out, dict) else {"xy": out}
    record = {"seed": seed, "eye": eye, **params}
    return RetinaLayout(name, np.asarray(parts["xy"]), radius_mm, parts.get("classes"),
                        parts.get("rings"), record)


def _signature_names(fn) -> set[str]:
    import inspect

    return set(inspect.signature(fn).parameters)
