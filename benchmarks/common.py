"""What every benchmark script shares: the import path, the command line, interleaving, host facts.

The scripts run as ``python benchmarks/bench_*.py`` (``benchmarks/`` is then ``sys.path[0]``)
and are imported by ``benchmarks/run.py`` (which puts ``benchmarks/`` on ``sys.path``); either
way ``import common`` finds this file, and importing it puts the repository root on
``sys.path`` so that ``biolab`` imports without an installed package.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Callable, Iterator, Sequence

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for _p in (str(ROOT), str(HERE)):
    if _p not in sys.path:
        sys.path.insert(0, _p)


def main(argv, doc: str, measure: Callable[[argparse.Namespace], dict | None], table: Callable[[dict], str],
         *, quick_help: str | None = None, options: Callable[[argparse.ArgumentParser], None] | None = None,
         headline: Callable[[dict], str] | None = None, footer: Callable[[dict], str] | None = None) -> int:
    """A benchmark's command line: parse, measure, print headline and table, write ``--json``.

    Parameters
    ----------
    argv : list of str or None
        The arguments (``None``: ``sys.argv[1:]``).
    doc : str
        The script's module docstring; its first line is the ``--help`` description.
    measure : callable
        ``measure(args) -> result``: runs the benchmark from the parsed arguments. ``None`` means
        it already printed all it had to say (an internal mode such as a child process's JSON
        line), so nothing is printed or written.
    table : callable
        ``table(result) -> str``: the script's Markdown table.
    quick_help : str, optional
        Help text of ``--quick`` (what the smoke run shrinks).
    options : callable, optional
        ``options(parser)`` adds the script's own options (after ``--quick``, before ``--json``,
        the order ``--help`` has always shown).
    headline, footer : callable, optional
        ``f(result) -> str``, printed before and after the table.

    Returns
    -------
    int
        The exit status, 0.
    """
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=quick_help)
    if options is not None:
        options(ap)
    ap.add_argument("--json", type=Path, help="write the result here")
    args = ap.parse_args(argv)
    res = measure(args)
    if res is None:
        return 0
    if headline is not None:
        print(headline(res))
    print(table(res))
    if footer is not None:
        print(footer(res))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return 0


def render_options(views: int, repeats: int, spp: int = 4) -> Callable[[argparse.ArgumentParser], None]:
    """``--views``, ``--spp`` and ``--repeats``, the options of the scripts that time renders.

    Parameters
    ----------
    views, repeats, spp : int
        The script's defaults (B views, interleaved repeats, samples per photoreceptor).

    Returns
    -------
    callable
        ``options(parser)`` for :func:`main`.
    """
    def options(ap: argparse.ArgumentParser) -> None:
        ap.add_argument("--views", type=int, default=views, help="B, views (film rows)")
        ap.add_argument("--spp", type=int, default=spp)
        ap.add_argument("--repeats", type=int, default=repeats)
    return options


def measure_renders(run: Callable[..., dict]) -> Callable[[argparse.Namespace], dict]:
    """``measure(args)`` for :func:`main` that calls ``run`` with :func:`render_options`' values and ``quick``."""
    return lambda a: run(views=a.views, spp=a.spp, repeats=a.repeats, quick=a.quick)


def alternating(keys: Sequence, repeats: int) -> Iterator[list]:
    """The order of each of ``repeats`` rounds over ``keys``: forward, reversed, forward, …

    Reversing every other round (A B B A …) makes slow drifts of a shared, noisy machine
    (other processes, clock changes) hit every variant alike, so medians compare fairly.

    Parameters
    ----------
    keys : sequence
        The variants (any iterable of keys, e.g. a dict).
    repeats : int
        The number of rounds.

    Returns
    -------
    iterator of list
        One list of all ``keys`` per round.
    """
    order = list(keys)
    for r in range(repeats):
        yield order if r % 2 == 0 else order[::-1]


def load_avg() -> list[float]:
    """The 1, 5 and 15 minute load averages, rounded: how busy the shared machine was."""
    return [round(x, 2) for x in os.getloadavg()]


def drjit_host() -> dict:
    """``threads`` (Dr.Jit's worker threads) and ``cpus`` (the machine's), for a result's record."""
    import drjit as dr

    return {"threads": dr.thread_count(), "cpus": os.cpu_count()}


def verdict(ok: bool) -> str:
    """``pass`` or ``FAIL``, as the summary tables write a bar's result."""
    return "pass" if ok else "FAIL"


def scipy_tracker_fit(tracker, x0, args):
    """What :meth:`biolab.cannon.BallTracker._robust_fit` replaced, as a drop-in: scipy's
    ``least_squares(loss="cauchy")`` on the tracker's own residuals and closed-form Jacobian
    (``tracker._model``), and the Gauss-Newton covariance from its result. Returns
    ``(parabola, covariance)``, or ``(None, None)`` when the fit is not finite."""
    import numpy as np
    from scipy.optimize import least_squares

    from biolab.cannon.perception import ANGLE_SCALE_DEG

    r = least_squares(lambda x: tracker._model(x, *args)[0], x0, jac=lambda x: tracker._model(x, *args)[1],
                      loss="cauchy", f_scale=np.sin(np.radians(ANGLE_SCALE_DEG)), max_nfev=200)
    if not np.all(np.isfinite(r.x)):
        return None, None
    return r.x, np.linalg.pinv(r.jac.T @ r.jac) * (2.0 * r.cost / max(r.fun.size - 6, 1))
