"""Matplotlib pictures of retinas: layouts (the paper's Fig. 4) and response maps (Figs. 6-7).

Every function takes numpy arrays and :class:`~biolab.retina.RetinaLayout` objects only, so any
result object can draw itself (``_repr_png_``) without this package knowing about it. Figures are
built as bare :class:`matplotlib.figure.Figure` objects on an Agg canvas, never through pyplot:
nothing changes the user's backend and no figure lingers in pyplot's registry.

Drawing convention: as seen from behind the eye looking along the gaze (see
:mod:`biolab.viz.raster`): the horizontal axis shows the eye-frame ``x`` in mm *decreasing* to
the right (the picture's right is the eye's right), the vertical axis ``y`` in mm, up. Faint
dashed circles mark retinal eccentricities in degrees.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from ..errors import BiolabError, check_range
from ..retina.layout import CLASSES, RetinaLayout
from .raster import response_extent, response_image
from .tonemap import check_onv, onv_colors, white_point

STYLES = ("dots", "raster")

#: Dot colours of the classes in a layout plot (on white).
CLASS_COLORS = {"L": "#c62828", "M": "#2e7d32", "S": "#1565c0", "rod": "#616161"}

_RING_STEPS_DEG = (0.1, 0.2, 0.5, 1, 2, 5, 10, 15, 20, 30, 45, 60)
_X_LABEL = "\u2190 eye's left      x (mm)      eye's right \u2192"
_DARK_TEXT = "0.85"


def figure_png(fig: Figure, *, dpi: float = 100) -> bytes:
    """PNG bytes of a figure; the figure is closed afterwards.

    Parameters
    ----------
    fig:
        A matplotlib figure (from this package or from pyplot).
    dpi:
        Resolution, dots per inch.

    Returns
    -------
    bytes
        The PNG file's contents.
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", facecolor=fig.get_facecolor())
    # Only pyplot keeps references to figures; release a pyplot figure so a notebook does not
    # show it a second time. Importing pyplot here would pick a backend, so only use it if loaded.
    pyplot = sys.modules.get("matplotlib.pyplot")
    if pyplot is not None:
        pyplot.close(fig)
    return buf.getvalue()


def save_png(fig: Figure, path, *, dpi: float = 150) -> Path:
    """Write a figure to a PNG file and close it.

    Parameters
    ----------
    fig:
        A matplotlib figure.
    path:
        Output file; its directory must exist.
    dpi:
        Resolution, dots per inch.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise BiolabError(f"cannot write {str(path)!r}: directory {str(path.parent)!r} does not exist")
    path.write_bytes(figure_png(fig, dpi=dpi))
    return path


def plot_layout(layout: RetinaLayout, ax=None, *, rings_deg=None, dot_size: float | None = None,
                color: str | None = None, title: str | None = None) -> Figure:
    """Photoreceptor positions of one retina as dots (the paper's Fig. 4).

    Parameters
    ----------
    layout:
        The retina.
    ax:
        Axes to draw into; ``None`` makes a new figure.
    rings_deg:
        Eccentricities (degrees) of the guide circles; ``None`` picks about four round values,
        ``()`` draws none.
    dot_size:
        Marker area in pt²; ``None`` scales it with the number of photoreceptors.
    color:
        One colour for all dots; ``None`` draws black, or colours by class (with a legend) when
        the layout has classes.
    title:
        Title; ``None`` names the eye, layout and count.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.
    """
    fig, ax = _axes(ax, dark=False)
    _draw_layout(ax, layout, rings_deg, dot_size, color, _layout_title(layout) if title is None else title)
    return fig


def plot_layouts(left: RetinaLayout, right: RetinaLayout, *, rings_deg=None,
                 dot_size: float | None = None, color: str | None = None) -> Figure:
    """The left and right retinas side by side, left eye on the left (the paper's Fig. 4).

    Parameters
    ----------
    left, right:
        The two retinas.
    rings_deg, dot_size, color:
        As for :func:`plot_layout`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _figure(2, dark=False)
    axes = fig.subplots(1, 2)
    for ax, layout, eye in zip(axes, (left, right), ("left", "right")):
        _draw_layout(ax, layout, rings_deg, dot_size, color, _layout_title(layout, eye))
    _share_limits(axes)
    return fig


def plot_response(onv, layout: RetinaLayout, ax=None, *, style: str = "dots", rings_deg=None,
                  dot_size: float | None = None, size: int = 512, max_distance_mm: float | None = None,
                  white=None, exposure: float = 1.0, percentile: float = 99.0, normalize: str = "class",
                  title: str | None = None) -> Figure:
    """A retinal response map: each photoreceptor at its position in its ONV colour, on black.

    Parameters
    ----------
    onv:
        ``3 * N`` RGB values (channel-major) or ``N`` spectral values of ``layout``.
    layout:
        The retina the ONV was sampled on.
    ax:
        Axes to draw into; ``None`` makes a new dark figure.
    style:
        ``"dots"``: one dot per photoreceptor, as in the paper's Figs. 6-7; ``"raster"``: the
        mosaic of :func:`biolab.viz.response_image`.
    rings_deg:
        Eccentricity guide circles, as for :func:`plot_layout`.
    dot_size:
        Marker area in pt² for ``"dots"``; ``None`` scales it with the number of photoreceptors.
    size, max_distance_mm:
        Pixels per side and reach of the ``"raster"`` style (:func:`biolab.viz.response_image`).
    white, exposure, percentile, normalize:
        The tone map (:func:`biolab.viz.onv_colors`).
    title:
        Title; ``None`` names the eye, layout, count and ONV kind.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _axes(ax, dark=True)
    _draw_response(ax, onv, layout, style, rings_deg, dot_size, size, max_distance_mm,
                   dict(white=white, exposure=exposure, percentile=percentile, normalize=normalize),
                   _response_title(onv, layout) if title is None else title)
    return fig


def plot_binocular(left_onv, left_layout: RetinaLayout, right_onv, right_layout: RetinaLayout, *,
                   style: str = "dots", rings_deg=None, dot_size: float | None = None, size: int = 512,
                   max_distance_mm: float | None = None, white=None, exposure: float = 1.0,
                   percentile: float = 99.0, normalize: str = "class") -> Figure:
    """Both eyes' response maps side by side, left eye on the left, on one brightness scale.

    Parameters
    ----------
    left_onv, left_layout, right_onv, right_layout:
        Each eye's ONV and retina.
    style, rings_deg, dot_size, size, max_distance_mm, exposure, percentile, normalize:
        As for :func:`plot_response`.
    white:
        White point; ``None`` computes one from both ONVs together (:func:`biolab.viz.white_point`),
        so equal radiance looks equally bright in the two eyes.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if white is None:
        white = white_point([left_onv, right_onv], [left_layout, right_layout],
                            percentile=percentile, normalize=normalize)
    tone = dict(white=white, exposure=exposure, percentile=percentile, normalize=normalize)
    fig = _figure(2, dark=True)
    axes = fig.subplots(1, 2)
    for ax, onv, layout, eye in zip(axes, (left_onv, right_onv), (left_layout, right_layout),
                                    ("left", "right")):
        _dark(ax)
        _draw_response(ax, onv, layout, style, rings_deg, dot_size, size, max_distance_mm, tone,
                       _response_title(onv, layout, eye))
    _share_limits(axes)
    return fig


def _figure(ncols: int, *, dark: bool) -> Figure:
    fig = Figure(figsize=(5.4 * ncols, 5.6), facecolor="black" if dark else "white")
    FigureCanvasAgg(fig)
    return fig


def _axes(ax, *, dark: bool):
    if ax is None:
        fig = _figure(1, dark=dark)
        ax = fig.add_subplot()
        if dark:
            _dark(ax)
    else:
        fig = ax.figure
        # A caller's axes keep their own text colours; only the retina's background turns black.
        if dark:
            ax.set_facecolor("black")
    return fig, ax


def _dark(ax) -> None:
    ax.set_facecolor("black")
    ax.tick_params(colors=_DARK_TEXT, which="both")
    for spine in ax.spines.values():
        spine.set_color("0.35")
    ax.xaxis.label.set_color(_DARK_TEXT)
    ax.yaxis.label.set_color(_DARK_TEXT)
    ax.title.set_color(_DARK_TEXT)


def _layout_title(layout: RetinaLayout, eye: str | None = None) -> str:
    eye = eye or layout.params.get("eye")
    head = f"{eye} eye\n" if eye else ""
    return f"{head}{layout.name}, n = {layout.n:,}"


def _response_title(onv, layout: RetinaLayout, eye: str | None = None) -> str:
    _, kind = check_onv(onv, layout)
    return f"{_layout_title(layout, eye)} ({'RGB' if kind == 'rgb' else 'spectral'} ONV)"


def _default_dot_size(n: int, dark: bool) -> float:
    # About 5,000 pt² of ink in total keeps 3,600 dots distinct yet the periphery visible; dots of
    # a response map are larger so that their colour reads against the black background.
    return float(np.clip((12000.0 if dark else 5000.0) / n, 0.05, 30.0))


def _draw_layout(ax, layout: RetinaLayout, rings_deg, dot_size, color, title) -> None:
    _check_layout(layout)
    s = _default_dot_size(layout.n, dark=False) if dot_size is None else _dot_size(dot_size)
    x, y = layout.xy[:, 0], layout.xy[:, 1]
    if color is None and layout.classes is not None:
        # One scatter in layout order: drawing class by class would paint the last class over
        # the others where dots overlap (the fovea) and misstate the mosaic there.
        palette = np.array([CLASS_COLORS[name] for name in CLASSES])
        ax.scatter(x, y, s=s, c=palette[layout.classes], linewidths=0)
        counts = np.bincount(layout.classes, minlength=len(CLASSES))
        handles = [Line2D([], [], ls="", marker="o", ms=4, mew=0, color=CLASS_COLORS[name],
                          label=f"{name} ({counts[code]:,})")
                   for code, name in enumerate(CLASSES) if counts[code]]
        ax.legend(handles=handles, loc="upper right", fontsize=8, frameon=False)
    else:
        ax.scatter(x, y, s=s, c="black" if color is None else color, linewidths=0)
    _frame(ax, layout, _dots_extent(layout), rings_deg, dark=False)
    ax.set_title(title, fontsize=10)


def _draw_response(ax, onv, layout, style, rings_deg, dot_size, size, max_distance_mm, tone, title):
    _check_layout(layout)
    if style not in STYLES:
        raise BiolabError(f"style={style!r} is not a response style; allowed: {', '.join(STYLES)}")
    if style == "raster":
        extent = response_extent(layout, max_distance_mm)
        image = response_image(onv, layout, size, extent_mm=extent, max_distance_mm=max_distance_mm, **tone)
        # Column 0 is the eye's left (+x): the image's extent runs from +E on the left to -E.
        ax.imshow(image, extent=(extent, -extent, -extent, extent), interpolation="nearest", origin="upper")
    else:
        colors = onv_colors(onv, layout, **tone)
        s = _default_dot_size(layout.n, dark=True) if dot_size is None else _dot_size(dot_size)
        # Brightest last, so a small bright object in the crowded fovea is not hidden by the
        # dark dots around it. The largest channel, not the sum, so that a spectral map's
        # class tints (whose sums differ) do not decide the order.
        order = np.argsort(colors.max(axis=1), kind="stable")
        ax.scatter(layout.xy[order, 0], layout.xy[order, 1], s=s, c=colors[order], linewidths=0)
        extent = _dots_extent(layout)
    _frame(ax, layout, extent, rings_deg, dark=True, rings_on_top=style == "raster")
    ax.set_title(title, fontsize=10, color=ax.title.get_color())


def _frame(ax, layout: RetinaLayout, extent: float, rings_deg, *, dark: bool,
           rings_on_top: bool = False) -> None:
    ax.set_xlim(extent, -extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xlabel(_X_LABEL, fontsize=9)
    ax.set_ylabel("y (mm)", fontsize=9)
    ring_color = "0.55" if dark else "0.6"
    for deg in _rings(layout, rings_deg):
        r = layout.radius_mm * np.radians(deg)
        # Under the dots, which they must not hide; over a raster, which would hide them.
        ax.add_patch(Circle((0.0, 0.0), r, fill=False, ls=(0, (3, 3)), lw=0.6, color=ring_color,
                            alpha=0.7, zorder=2 if rings_on_top else 0))
        # Labels sit on the upper-right diagonal of the picture: picture right is -x.
        ax.text(-r * np.sqrt(0.5), r * np.sqrt(0.5), f"{deg:g}\u00b0", color=ring_color, fontsize=7,
                ha="left", va="bottom")


def _dots_extent(layout: RetinaLayout) -> float:
    # At least 1 degree of retina, so a layout of one photoreceptor at the fovea still has axes.
    reach = float(np.max(np.hypot(layout.xy[:, 0], layout.xy[:, 1])))
    return 1.06 * max(reach, layout.radius_mm * np.radians(1.0))


def _rings(layout: RetinaLayout, rings_deg) -> list[float]:
    if rings_deg is not None:
        return [check_range("eccentricity rings", "rings_deg", d, 1e-6, 180.0) for d in rings_deg]
    top = float(layout.eccentricity_deg.max())
    # The smallest round step giving at most four or five circles: 20, 40, 60, 80 deg for 84 deg.
    step = next((s for s in _RING_STEPS_DEG if top / s <= 4.5), _RING_STEPS_DEG[-1])
    return [step * k for k in range(1, int(top // step) + 1)]


def _share_limits(axes) -> None:
    extent = max(abs(ax.get_xlim()[0]) for ax in axes)
    for ax in axes:
        ax.set_xlim(extent, -extent)
        ax.set_ylim(-extent, extent)


def _dot_size(value) -> float:
    return check_range("retina plot", "dot_size", value, 1e-6, 1e4)


def _check_layout(layout) -> None:
    if not isinstance(layout, RetinaLayout):
        raise BiolabError(f"expected a RetinaLayout to draw, got {type(layout).__name__}")
