"""Pictures of retinas: layouts (the paper's Fig. 4) and ONV response maps (Figs. 6-7).

Retinas are drawn as seen from behind the eye looking along the gaze: the picture's right is the
eye's right (``-x`` in the eye frame), up is ``+y``, axes in mm on the flattened retina. The
functions take numpy arrays and layouts only; ``*_png`` helpers give bytes for ``_repr_png_``.

>>> import biolab, numpy as np
>>> from biolab.viz import plot_response, figure_png
>>> left = biolab.make_layout("noisy_log_polar", eye="left")
>>> png = figure_png(plot_response(np.ones(3 * left.n), left))
"""

from .raster import photoreceptor_reach, pixel_centres, response_extent, response_image
from .retina_plots import (figure_png, plot_binocular, plot_layout, plot_layouts, plot_response,
                           save_png)
from .tonemap import CLASS_TINTS, check_onv, onv_colors, srgb_encode, tone_map, white_point

__all__ = ["CLASS_TINTS", "check_onv", "figure_png", "onv_colors", "photoreceptor_reach",
           "pixel_centres", "plot_binocular", "plot_layout", "plot_layouts", "plot_response",
           "response_extent", "response_image", "save_png", "srgb_encode", "tone_map", "white_point"]
