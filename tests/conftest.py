"""Shared fixtures of the rendering tests.

The rendering tests pin the CPU variants (``llvm_ad_rgb``, ``llvm_ad_spectral``) rather than the
``rgb``/``spectral`` modes, so that they run the same kernels with or without a GPU. Nothing here
is autouse: tests that need no Mitsuba (layouts, pictures) never import it.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import biolab  # noqa: F401 - first, so MuJoCo's headless GL (EGL) is chosen before any test imports mujoco


@pytest.fixture
def rgb():
    """Select ``llvm_ad_rgb`` (and register the lab's plugins for it); returns the variant."""
    import biolab

    return biolab.use_variant("llvm_ad_rgb")


@pytest.fixture
def spectral():
    """Select ``llvm_ad_spectral``; returns the variant."""
    import biolab

    return biolab.use_variant("llvm_ad_spectral")


@pytest.fixture(scope="module")
def rgb_module():
    """Module-wide ``llvm_ad_rgb``, for module-scoped fixtures that load scenes or render."""
    import biolab

    return biolab.use_variant("llvm_ad_rgb")


@pytest.fixture(scope="module")
def spectral_module():
    """Module-wide ``llvm_ad_spectral``."""
    import biolab

    return biolab.use_variant("llvm_ad_spectral")


def constant_env(radiance, *, spectral: bool = False) -> dict:
    """A constant environment emitter of radiance ``radiance`` (an RGB triple or a float).

    In spectral variants a plain float becomes a D65-shaped spectrum; ``spectral=True`` gives
    a flat (equal-energy) spectrum of that value per nm instead.
    """
    if spectral:
        return {"type": "constant", "radiance": {"type": "uniform", "value": float(radiance)}}
    return {"type": "constant", "radiance": {"type": "rgb", "value": list(np.broadcast_to(radiance, 3).tolist())}}


def ray_sphere_hits(origins, directions, center, radius):
    """Numpy oracle: whether each ray ``o + t d`` (t > 0) meets the sphere, and its margin.

    Returns ``(hit, margin)``: ``margin`` is the angular distance (radians, seen from the ray
    origin) between the ray and the sphere's silhouette, negative inside; rays with a small
    ``|margin|`` are too close to the silhouette to judge in float32.
    """
    o = np.asarray(origins, float)
    d = np.asarray(directions, float)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    oc = np.asarray(center, float) - o
    along = np.sum(oc * d, axis=-1)
    dist_line = np.linalg.norm(oc - along[..., None] * d, axis=-1)
    # The sphere lies ahead of every ray origin in these tests (checked by the caller), so the
    # ray meets it exactly when the line passes within ``radius`` of the centre, going forwards.
    hit = (dist_line < radius) & (along > 0)
    margin = (dist_line - radius) / np.linalg.norm(oc, axis=-1)
    return hit, margin


def run_biolab(*args, cwd=None, env=None, timeout=120) -> subprocess.CompletedProcess:
    """Run ``python -m biolab ARGS`` in a subprocess, text output captured."""
    return subprocess.run([sys.executable, "-m", "biolab", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """The CLI's contract for bad input: exit 2, one stderr line ``biolab: error: …``, no traceback."""
    err = proc.stderr
    assert proc.returncode == 2, f"exit status {proc.returncode}, stderr:\n{err}"
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one stderr line, got:\n{err}"
    assert lines[0].startswith("biolab: error: "), lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


@pytest.fixture
def one_torch_thread():
    """One torch thread for the test: tiny networks gain nothing from more, and on a shared machine
    waiting threads spin and slow everything down."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def interrupted_inside_drjit(*args, **kwargs):
    """Stands in for ``mi.render``: a Ctrl-C as Dr.Jit wraps it while its custom operation
    processes mi.render's arguments, two RuntimeErrors deep (as seen in a killed synthesis run)."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise RuntimeError("drjit.CustomOp.add_input(): error encountered") from exc
    except RuntimeError as exc:
        raise RuntimeError("drjit.custom(): error while performing a custom operation") from exc
