"""Closed-loop foveation evaluation: mechanics (an oracle), the baseline, and that it can fail."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from biolab.data import EVAL_RANGES, PairRenderer, TargetRanges, labels
from biolab.eval import CentroidBaseline, closed_loop, evaluate, eye_frame_directions, summarise

SMALL = {"rings": 24, "angles": 48}


@pytest.fixture(scope="module")
def renderer(rgb_module):
    return PairRenderer(batch=64, spp=1, layout_params=SMALL)


def _oracle(onv, gaze, truth):
    return labels(truth["target"], truth["gaze"])[:, truth["eye"]]


_oracle.wants_truth = True


def test_oracle_foveates_in_one_saccade_and_baseline_on_centred_targets(renderer):
    dirs = eye_frame_directions(renderer)
    assert np.allclose(np.linalg.norm(dirs, axis=2), 1, atol=1e-6)
    near = replace(EVAL_RANGES, ecc_max_deg=4.0, ecc_power=1.0)
    raw = closed_loop(renderer, {"oracle": {"left": _oracle, "right": _oracle},
                                 "centroid": {"left": CentroidBaseline(dirs[0], area_weighted=True)},
                                 "stay": {"left": lambda onv, gaze: np.zeros((len(onv), 2))}},
                      n=40, ranges=near, progress=False)
    assert raw["errors"]["oracle"]["left"][1:].max() < 1e-6
    assert raw["errors"]["oracle"]["right"][1:].max() < 1e-6
    stay = raw["errors"]["stay"]["left"]
    assert np.allclose(stay, raw["eccentricity"][:, 0][None], atol=1e-6)     # no saccade: initial error
    base = raw["errors"]["centroid"]["left"]
    assert np.median(base[3]) < 1.5 and np.median(base[3]) < np.median(base[0])


def test_a_wrong_network_fails_the_table(renderer, tmp_path):
    """An untrained network (through the real model-file path) is far off; the summary says so."""
    from biolab.nets import VisionDNN
    from biolab.nets.scaled import ScaledNet

    f = renderer.features
    net = ScaledNet(VisionDNN(f, 2, hidden=(8,), seed=0), np.zeros(f), np.ones(f), [20.0, -15.0], [1.0, 1.0])
    attrs = {"layout": "noisy_log_polar", "layout_params": SMALL, "seeds": {"data": 0, "retina": 0},
             "scene": "foveation", "spp": 1, "variant": "llvm_ad_rgb", "features": f}
    net.meta = {"dataset_attrs": attrs, "eye": "left"}
    net.eval()
    summary = evaluate({"left": net}, out_dir=tmp_path, n=64, batch=64, int8=True, progress=False)
    within = summary["methods"]["network"]["left"]["3"]["within"]
    assert within["median"] > 10
    fast = summary["methods"]["network, int8"]["left"]["3"]["within"]       # the control loop's path
    assert abs(fast["median"] - within["median"]) < 0.05 * within["median"]
    base = summary["methods"]["centroid, area-weighted"]["left"]["3"]["within"]
    assert base["median"] < within["median"]
    assert json.loads((tmp_path / "foveation_eval.json").read_text())["methods"]["network"]
    assert "| saccade |" in (tmp_path / "foveation_eval.md").read_text()
    assert (tmp_path / "foveation_eval.png").stat().st_size > 1000


def test_eval_targets_are_outside_the_training_sizes_and_colours(renderer):
    raw = closed_loop(renderer, {"stay": {"left": lambda onv, gaze: np.zeros((len(onv), 2))}}, n=300,
                      progress=False)
    r = raw["targets"]["radius"]
    lo, hi = TargetRanges().radius_m
    assert ((r < lo) | (r > hi)).all()
    saturation = lambda rgb: 1 - min(rgb) / max(rgb)
    assert min(map(saturation, EVAL_RANGES.colors)) > max(map(saturation, TargetRanges().colors)) + 0.3
    s = summarise(raw)
    assert sum(b["count"] for b in s["methods"]["stay"]["left"]["1"]["bins"]) == 300
