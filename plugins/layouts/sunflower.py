"""A sunflower retina: the worked example of a third-party layout plugin file.

A plugin file is an ordinary Python file that registers layouts when it is imported. The lab
imports every ``.py`` file in its own ``plugins/layouts/`` folder and in the ``layouts/``
subfolder of each folder on ``BIOLAB_PLUGIN_PATH`` (``os.pathsep``-separated) the first time a
layout name is looked up, once per process. Copy this file into such a folder, rename the
layout, and ``biolab.make_layout("sunflower", n=1000)`` or ``biolab layout sunflower`` finds it.
A plugin needs nothing from the lab but ``biolab`` itself: ``register_layout`` to register, and
:func:`biolab.errors.check_range` to turn bad parameters into one-line errors.

The layout is Vogel's spiral (Vogel 1979) on the spherical retina: ``n`` photoreceptors with equal
retinal area each, out to eccentricity ``fov_deg / 2``, at the golden angle from one another.
"""

import numpy as np

import biolab
from biolab.errors import check_range


@biolab.register_layout("sunflower")
def sunflower(n: int = 3600, fov_deg: float = 167.5, radius_mm: float = 12.0):
    """``n`` photoreceptors uniform in retinal area on a golden-angle spiral.

    Parameters
    ----------
    n:
        Number of photoreceptors, in [1, 10_000_000].
    fov_deg:
        Full field of view in degrees, in [1, 359]; the spiral ends at ``fov_deg / 2``.
    radius_mm:
        Radius of the eye's sphere (the lab supplies it).

    Returns
    -------
    numpy.ndarray
        (n, 2) positions in mm on the flattened retina.
    """
    owner = "layout 'sunflower'"
    n = check_range(owner, "n", n, 1, 10_000_000, integer=True)
    fov_deg = check_range(owner, "fov_deg", fov_deg, 1.0, 359.0)
    # The spherical cap out to psi has area 2 pi R² (1 - cos psi); equal area per photoreceptor
    # puts the k-th at the cap holding (k + 1/2) / n of the total.
    u = (np.arange(n) + 0.5) / n
    psi = np.arccos(1.0 - u * (1.0 - np.cos(np.radians(fov_deg / 2))))
    a = np.arange(n) * np.pi * (3.0 - np.sqrt(5.0))
    r = radius_mm * psi  # arc length: the flattened retina is azimuthal-equidistant
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
