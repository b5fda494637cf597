"""Error plots of reaches: effector-to-target distance against time, and final-error histograms."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..control import ReachReport
from ..errors import BiolabError
from .episode import ReachEpisode


def _figure(width: float, height: float, columns: int = 1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig, [fig.add_subplot(1, columns, k + 1) for k in range(columns)]


def plot_distances(episodes: Sequence[ReachEpisode], ax=None):
    """Effector-to-target distance (cm) against time, one line per episode.

    Parameters
    ----------
    episodes:
        :class:`~biolab.reaching.ReachEpisode` objects (any complexes; the legend names them).
    ax:
        Axes to draw on; default a new figure.

    The paths' duration is marked by a dotted line when all episodes share it.

    Returns
    -------
    matplotlib.figure.Figure
    """
    episodes = list(episodes)
    if not episodes:
        raise BiolabError("plot_distances needs at least one episode")
    fig, (ax,) = _figure(6.0, 3.4) if ax is None else (ax.figure, (ax,))
    groups = sorted({e.group for e in episodes})
    colours = dict(zip(groups, ("tab:green", "tab:purple", "tab:blue", "tab:orange")))
    for k, e in enumerate(episodes):
        first = all(o.group != e.group for o in episodes[:k])
        ax.plot(e.time, 100 * e.distance, color=colours[e.group], lw=1.2, alpha=0.8,
                label=e.group.replace("_", " ") if first else None)
    durations = {e.duration for e in episodes}
    if len(durations) == 1:
        ax.axvline(durations.pop(), color="0.5", ls=":", lw=1, label="end of the path")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("effector to target (cm)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_final_errors(reports: ReachReport | Sequence[ReachReport], bins: int = 12):
    """Histograms of the final errors (cm) of :func:`biolab.control.reach_trials` reports, one panel each.

    Parameters
    ----------
    reports:
        One :class:`~biolab.control.ReachReport` or several (e.g. an arm's and a leg's).
    bins:
        Histogram bins (log-spaced: errors span mm to dm).

    Returns
    -------
    matplotlib.figure.Figure
    """
    reports = [reports] if isinstance(reports, ReachReport) else list(reports)
    if not reports or any(not r.final_error for r in reports):
        raise BiolabError("plot_final_errors needs reports with at least one trial each")
    fig, axes = _figure(3.6 * len(reports), 3.2, len(reports))
    for ax, r in zip(axes, reports):
        _histogram(ax, r, bins)
    fig.tight_layout()
    return fig


def _histogram(ax, report: ReachReport, bins: int) -> None:
    err = 100 * np.asarray(report.final_error)
    edges = np.geomspace(max(err.min(), 1e-2) / 1.2, max(err.max(), 1e-2) * 1.2, bins + 1)
    from matplotlib.ticker import FuncFormatter, MaxNLocator, NullFormatter

    ax.hist(err, bins=edges, color="0.35")
    ax.set_xscale("log")
    # Over a decade or two matplotlib labels every minor tick in 2×10⁻¹ notation, and the labels
    # overlap: plain 1-2-5 ticks instead.
    for mantissas in ([1, 2, 5], range(1, 10)):      # every digit when the errors span less than 2.5×
        ticks = (10.0 ** np.arange(-2, 3)[:, None] * np.array(mantissas)).ravel()
        ticks = ticks[(ticks >= edges[0]) & (ticks <= edges[-1])]
        if len(ticks) >= 3:
            break
    ax.set_xticks(ticks)
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    median = float(np.median(err))
    ax.axvline(median, color="tab:red", lw=1.2, label=f"median {median:.1f} cm")
    ax.set_xlabel("final error (cm)")
    ax.set_ylabel("trials")
    ax.set_title(f"{report.group.replace('_', ' ')}: {len(err)} trials", fontsize=9)
    ax.legend(fontsize=8)


@dataclass
class ReachErrors:
    """Recorded reaches and their report (:func:`biolab.reaching.reach_episodes`), shown as error plots."""

    episodes: list
    report: ReachReport

    def figure(self):
        """Distance against time (left) beside the final-error histogram (right)."""
        fig, (left, right) = _figure(10.0, 3.4, 2)
        plot_distances(self.episodes, ax=left)
        _histogram(right, self.report, 12)
        fig.tight_layout()
        return fig

    def summary(self) -> dict:
        return self.report.summary()

    def _repr_png_(self) -> bytes:
        from ..viz import figure_png

        return figure_png(self.figure())

    def __repr__(self) -> str:
        s = self.summary()
        return (f"ReachErrors({len(self.episodes)} episodes; {s['group']}: {s['trials']} trials, final error "
                f"median {100 * s['final_error_median_m']:.1f} cm, 95th pct {100 * s['final_error_p95_m']:.1f} cm)")
