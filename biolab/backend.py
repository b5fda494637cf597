"""Choosing the Mitsuba variant, and the LLVM check that must precede the first kernel.

The one switch
--------------
The variant is set by :func:`use_variant` (``--variant`` on the command line), else by the
environment variable ``BIOLAB_VARIANT``, else ``rgb``. It accepts a Mitsuba variant name
(``llvm_ad_rgb``, ``cuda_ad_spectral``, …) or a mode:

``rgb``
    RGB rendering, the paper's ONVs: ``cuda_ad_rgb`` where a CUDA GPU exists, else ``llvm_ad_rgb``.
``spectral``
    spectral rendering for cone (L, M, S) and rod responses: ``cuda_ad_spectral`` or
    ``llvm_ad_spectral``.

Why the LLVM check
------------------
Dr.Jit 1.5's LLVM backend aborts the whole process (an uncatchable ``LLVM ERROR``) when the
libLLVM it found is LLVM 15, and refuses LLVM 14. It loads the newest ``libLLVM*.so`` on the
system, or ``DRJIT_LIBLLVM_PATH``. biolab asks Dr.Jit which LLVM it loaded before any kernel is
compiled and refuses anything older than LLVM 19 with a message naming the fix.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from functools import lru_cache

from .errors import BiolabError

MIN_LLVM = 19
MODES = ("rgb", "spectral")
_FIX = ("install Debian's libllvm19 (apt-get install libllvm19) or point DRJIT_LIBLLVM_PATH "
        "at a libLLVM.so of version 19 or newer")


def check_llvm(version: tuple[int, int, int] | None = None) -> tuple[int, int, int]:
    """Refuse an LLVM that Dr.Jit cannot use; return the loaded version.

    Parameters
    ----------
    version:
        The version to judge; by default the one Dr.Jit loads (``drjit.detail.llvm_version()``).

    Raises
    ------
    BiolabError
        If no LLVM was found or it is older than LLVM 19.
    """
    if version is None:
        import drjit as dr

        version = tuple(dr.detail.llvm_version())
    if version[0] < 0:
        raise BiolabError(f"Dr.Jit found no LLVM library for its CPU backend: {_FIX}")
    if version[0] < MIN_LLVM:
        raise BiolabError(f"Dr.Jit loaded LLVM {'.'.join(map(str, version))}, which aborts or is "
                          f"refused by drjit 1.5; biolab needs LLVM >= {MIN_LLVM}: {_FIX}")
    return version


@lru_cache(maxsize=1)
def _has_cuda() -> bool:
    import drjit as dr

    try:
        return bool(dr.has_backend(dr.JitBackend.CUDA))
    except Exception:  # no driver at all
        return False


def resolve_variant(name: str | None = None) -> str:
    """The Mitsuba variant that ``name`` (a mode, a variant or ``None``) selects."""
    import mitsuba as mi

    name = name or os.environ.get("BIOLAB_VARIANT") or "rgb"
    if name in MODES:
        return f"{'cuda' if _has_cuda() else 'llvm'}_ad_{name}"
    if name not in mi.variants():
        raise BiolabError(f"unknown variant {name!r}; use one of: {', '.join(MODES)}, "
                          f"{', '.join(v for v in mi.variants() if '_ad_' in v)}")
    return name


def use_variant(name: str | None = None) -> str:
    """Select the Mitsuba variant, check LLVM, and register the lab's Mitsuba plugins.

    Safe to call repeatedly; switching variant in one process is allowed (Mitsuba keeps one
    set of plugins per variant, and the lab registers its own for each).

    Parameters
    ----------
    name:
        A mode (``"rgb"``, ``"spectral"``) or a Mitsuba variant name; ``None`` keeps the current
        variant if one is set, else reads ``BIOLAB_VARIANT``.

    Returns
    -------
    str
        The active variant.
    """
    import mitsuba as mi

    if name is None and mi.variant() is not None and _registered(mi.variant()):
        return mi.variant()
    target = resolve_variant(name)
    if target.startswith("llvm"):
        check_llvm()
    mi.set_variant(target)
    _register_plugins(target)
    return target


def variant() -> str:
    """The active variant, selecting the default one first if none is set."""
    return use_variant(None)


def is_spectral() -> bool:
    """Whether the active variant renders spectra."""
    return "spectral" in variant()


_REGISTERED: set[str] = set()


def _registered(v: str) -> bool:
    return v in _REGISTERED


def _register_plugins(v: str) -> None:
    if v in _REGISTERED:
        return
    from .registry import _import_file
    from .resources import plugins_dir

    # The sensor class derives from the variant's mi.Sensor, so the plugin file is executed
    # once per variant, each time under its own module name.
    _import_file(plugins_dir() / "retina.py", f"biolab_plugins.mitsuba.retina_{v}")
    _REGISTERED.add(v)


@contextmanager
def drjit_threads(count: int):
    """Run the block with ``count`` Dr.Jit worker threads (the LLVM backend's pool), then restore
    the pool's size. The results do not depend on it (the same ONVs bit for bit; the kernels
    are the same, only split over fewer threads).

    Why a loop wants fewer: after each kernel the pool's workers keep spinning for work, 10-20 ms
    here, about a whole vision frame of the cannon loop, so a torch product run between two
    renders shares the cores with them (``biolab.cannon.loop``).
    """
    import drjit as dr

    before = dr.thread_count()
    dr.set_thread_count(max(int(count), 1))
    try:
        yield
    finally:
        dr.set_thread_count(before)
