"""The variant switch and the LLVM guard of :mod:`biolab.backend`.

Oracles: Dr.Jit's own report of the LLVM it loaded (``drjit.detail.llvm_version()``), Mitsuba's
list of variants, and a real subprocess pointed at Debian's libLLVM-15 — the library that makes
drjit 1.5 abort the whole process — which must instead exit 2 with the lab's one-line message.
"""

from __future__ import annotations

import glob
import os

import pytest

import biolab
from biolab.backend import MIN_LLVM, MODES, check_llvm, resolve_variant
from conftest import assert_one_line_error, run_biolab


@pytest.mark.parametrize("version", [(15, 0, 6), (14, 0, 6), (18, 1, 8), (-1, -1, -1)])
def test_old_or_missing_llvm_is_refused_with_the_fix(version):
    with pytest.raises(biolab.BiolabError) as info:
        check_llvm(version)
    msg = str(info.value)
    assert "\n" not in msg
    assert "libllvm19" in msg and "DRJIT_LIBLLVM_PATH" in msg
    if version[0] >= 0:
        assert ".".join(map(str, version)) in msg and f">= {MIN_LLVM}" in msg
    else:
        assert "no LLVM" in msg


@pytest.mark.parametrize("version", [(19, 1, 7), (20, 0, 0)])
def test_new_llvm_passes(version):
    assert check_llvm(version) == version


def test_loaded_llvm_is_new_enough():
    import drjit as dr

    loaded = tuple(dr.detail.llvm_version())
    assert loaded[0] >= MIN_LLVM, loaded
    assert check_llvm() == loaded


def _libllvm15():
    patterns = ["/usr/lib/*/libLLVM-15.so*", "/usr/lib/llvm-15/lib/libLLVM*.so*", "/usr/lib64/libLLVM-15.so*"]
    found = sorted(p for pat in patterns for p in glob.glob(pat) if os.path.isfile(p))
    return found[0] if found else None


def test_cli_with_llvm15_exits_cleanly(tmp_path):
    lib = _libllvm15()
    if lib is None:
        pytest.skip("no libLLVM-15 on this machine to point DRJIT_LIBLLVM_PATH at")
    env = {**os.environ, "DRJIT_LIBLLVM_PATH": lib, "BIOLAB_VARIANT": "llvm_ad_rgb"}
    proc = run_biolab("onv", "foveation", "-o", tmp_path / "X.npz", "--spp", "1", cwd=tmp_path, env=env)
    # An abort would be a negative status (SIGABRT) or 134, with "LLVM ERROR" on stderr.
    assert "LLVM ERROR" not in proc.stderr
    line = assert_one_line_error(proc, "LLVM 15", "libllvm19", "DRJIT_LIBLLVM_PATH")
    assert f">= {MIN_LLVM}" in line
    assert not (tmp_path / "X.npz").exists()


def test_unknown_variant_lists_modes():
    for bad in ("llvm_ad_rbg", "gpu"):
        with pytest.raises(biolab.BiolabError) as info:
            resolve_variant(bad)
        msg = str(info.value)
        assert "\n" not in msg and repr(bad) in msg
        for mode in MODES:
            assert mode in msg
        assert "llvm_ad_rgb" in msg and "llvm_ad_spectral" in msg
    with pytest.raises(biolab.BiolabError, match="unknown variant"):
        biolab.use_variant("llvm_ad_rbg")


def test_modes_resolve_to_the_available_backend(monkeypatch):
    from biolab import backend

    monkeypatch.delenv("BIOLAB_VARIANT", raising=False)
    device = "cuda" if backend._has_cuda() else "llvm"
    assert resolve_variant("rgb") == f"{device}_ad_rgb"
    assert resolve_variant("spectral") == f"{device}_ad_spectral"
    assert resolve_variant(None) == f"{device}_ad_rgb"  # the default mode
    assert resolve_variant("llvm_ad_spectral") == "llvm_ad_spectral"  # variant names pass through
    monkeypatch.setenv("BIOLAB_VARIANT", "spectral")
    assert resolve_variant(None) == f"{device}_ad_spectral"


def test_no_gpu_here_means_llvm():
    from biolab import backend

    if backend._has_cuda():
        pytest.skip("a CUDA device is present: the rgb mode resolves to cuda_ad_rgb")
    assert resolve_variant("rgb") == "llvm_ad_rgb"


def test_use_variant_switches_and_reports(rgb):
    import mitsuba as mi

    assert biolab.use_variant("llvm_ad_spectral") == "llvm_ad_spectral" == mi.variant()
    assert biolab.variant() == "llvm_ad_spectral"  # None keeps the current one
    assert biolab.use_variant("llvm_ad_rgb") == "llvm_ad_rgb" == mi.variant()
    # The retina sensor is registered in both.
    assert mi.load_dict({"type": "retina", "layout": "uniform", "layout_n": 10}).film().size()[0] == 10
