"""Training: the dataset contract and reader, split, bounded memory, fit, early stopping, resume
after SIGKILL, model files and the CLI.

Oracles: a synthetic dataset whose labels are a known linear function of the ONVs (so a trained
model has a known error floor), independent recomputation of the logged validation MSE from the
saved model on raw ONVs, tracemalloc for the reader's memory, an uninterrupted run for the
resumed one, and the error contract (one-line BiolabError, CLI exit 2).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
import tracemalloc

import numpy as np
import pytest
import torch

from biolab import BiolabError
from biolab.train import DEFAULTS, ChunkStream, FoveationData, fit, load_model, read_log, save_model
from biolab.train.checkpoint import load_checkpoint
from biolab.train.synthetic import write_synthetic
from conftest import assert_one_line_error, run_biolab

TINY_NET = dict(hidden=[16, 8])
ONE_THREAD = {**os.environ, "OMP_NUM_THREADS": "1"}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """1,000 pairs of 24 features in chunks of 50 (20 chunks)."""
    return write_synthetic(tmp_path_factory.mktemp("data") / "small", 1000, features=24, chunk=50,
                           noise_deg=0.1)


def test_reader_contract(small):
    data = FoveationData(small, eye="right")
    assert (data.n, data.chunk, data.num_chunks, data.num_features) == (1000, 50, 20, 24)
    x, y = data.read_chunk(19)
    assert x.dtype == np.float32 and x.shape == (50, 24) and y.shape == (50, 2)
    import zarr

    g = zarr.open_group(str(small), mode="r")
    np.testing.assert_array_equal(x, g["onv"][950:1000, 1].astype(np.float32))
    np.testing.assert_array_equal(y, g["label"][950:1000, 1])


def test_only_rows_below_n_are_read(tmp_path):
    import zarr

    path = write_synthetic(tmp_path / "d", 120, features=6, chunk=50)
    g = zarr.open_group(str(path), mode="r+")
    g.attrs["n"] = 75          # a killed synthesis: rows ≥ 75 allocated, not valid
    data = FoveationData(path)
    assert data.num_chunks == 2 and data.bounds(1) == (50, 75)
    split = data.split(0)
    assert split.num_train + split.num_val == 75
    assert sum(len(x) for x, _ in ChunkStream(data, split.train, 7).epoch(0)) == split.num_train


def test_split_is_exact_disjoint_and_seeded(small):
    data = FoveationData(small)
    a, b, c = data.split(1), data.split(1), data.split(2)
    assert a.num_val == 100 and a.num_train == 900          # the paper's 10%
    for tr, va in zip(a.train, a.val):
        assert not set(tr) & set(va) and len(tr) + len(va) == 50
    assert all(np.array_equal(x, y) for x, y in zip(a.val, b.val))
    assert not all(np.array_equal(x, y) for x, y in zip(a.val, c.val))


def test_stream_visits_every_row_once_in_a_seeded_order(small):
    data = FoveationData(small)
    split = data.split(0)
    stream = ChunkStream(data, split.train, batch=64, seed=3, buffer_chunks=3)
    expected = np.concatenate([data.read_chunk(i, r)[1] for i, r in enumerate(split.train)])
    got = [y for _, y in stream.epoch(0)]
    assert [len(y) for y in got[:-1]] == [64] * (len(got) - 1) and len(got) == len(stream)
    got = np.concatenate(got)
    key = lambda a: a[np.lexsort(a.T)]
    np.testing.assert_array_equal(key(got), key(expected))            # a permutation of the split
    again = np.concatenate([y for _, y in ChunkStream(data, split.train, 64, seed=3, buffer_chunks=3).epoch(0)])
    other = np.concatenate([y for _, y in stream.epoch(1)])
    np.testing.assert_array_equal(got, again)
    assert not np.array_equal(got, other)


def test_stream_memory_is_bounded_by_chunks_not_dataset(tmp_path):
    # 60 chunks of 200 × 2 × 512 float16; an epoch may hold buffer_chunks decoded chunks (float32).
    path = write_synthetic(tmp_path / "big", 12_000, features=512, chunk=200)
    data = FoveationData(path)
    split = data.split(0)
    stream = ChunkStream(data, split.train, batch=128, buffer_chunks=2)
    chunk_f32 = 200 * 512 * 4
    tracemalloc.start()
    rows = sum(len(x) for x, _ in stream.epoch(0))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert rows == split.num_train
    assert stream.max_held == 2
    dataset_f32 = data.n * 512 * 4                               # 24.6 MB for one eye
    assert peak < 8 * chunk_f32 < dataset_f32 / 7, (peak, chunk_f32)


def test_fit_learns_and_saved_model_maps_raw_onvs(small, tmp_path):
    path = fit(small, tmp_path / "run", net=TINY_NET, epochs=40, batch=32, lr=3e-3, lr_decay=0,
               progress=False)
    log = read_log(tmp_path / "run" / "log.csv")
    var = np.var(np.concatenate([FoveationData(small).read_chunk(i)[1] for i in range(20)]), axis=0).mean()
    best = min(r["val_mse"] for r in log)
    assert best < 0.05 * var, (best, var)                     # learned most of the linear map
    model = load_model(path)
    # Independent check: the model file, fed raw ONVs of the validation rows, reproduces the best
    # logged validation MSE (normalisation travels inside the model).
    data = FoveationData(small)
    split = data.split(0)
    x = np.concatenate([data.read_chunk(i, r)[0] for i, r in enumerate(split.val)])
    y = np.concatenate([data.read_chunk(i, r)[1] for i, r in enumerate(split.val)])
    with torch.no_grad():
        mse = float(((model(torch.from_numpy(x)) - torch.from_numpy(y)) ** 2).mean())
    assert mse == pytest.approx(best, rel=1e-4)
    assert model.meta["config"]["eye"] == "left" and model.meta["dataset_attrs"]["n"] == 1000
    assert model.meta["best"]["val_mse"] == pytest.approx(best)
    assert (tmp_path / "run" / "val_mse.png").read_bytes()[:4] == b"\x89PNG"


def test_same_seed_same_weights(small, tmp_path):
    kw = dict(net=TINY_NET, epochs=2, batch=64, progress=False)
    a = load_model(fit(small, tmp_path / "a", seed=5, **kw)).state_dict()
    b = load_model(fit(small, tmp_path / "b", seed=5, **kw)).state_dict()
    c = load_model(fit(small, tmp_path / "c", seed=6, **kw)).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["net.layers.0.weight"], c["net.layers.0.weight"])


def test_early_stopping_after_patience_epochs_without_improvement(small, tmp_path):
    # lr = 0: the validation MSE never changes, so epoch 1 is the best and 3 more end the run.
    fit(small, tmp_path / "r", net=TINY_NET, epochs=50, lr=0.0, patience=3, progress=False)
    ckpt = load_checkpoint(tmp_path / "r" / "checkpoint.pt")
    assert ckpt["stopped"] == "early_stopping" and len(ckpt["history"]) == 4


_KILLABLE = """
import sys
from biolab.train import fit
fit(sys.argv[1], sys.argv[2], net=dict(hidden=[64, 64]), epochs=6, batch=16, lr_decay=1e-3,
    patience=100, progress=False)
"""


def test_resume_after_sigkill_equals_uninterrupted_run(small, tmp_path):
    run = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", _KILLABLE, str(small), str(run)], env=ONE_THREAD)
    log = run / "log.csv"
    deadline = time.time() + 60
    while time.time() < deadline and not (log.exists() and len(log.read_text().splitlines()) >= 3):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(read_log(log))
    assert 2 <= done < 6, f"kill came too late ({done} epochs done)"
    # The rerun continues from the last complete epoch …
    fit(small, run, net=dict(hidden=[64, 64]), epochs=6, batch=16, lr_decay=1e-3, patience=100,
        progress=False)
    assert [r["epoch"] for r in read_log(log)] == list(range(1, 7))
    # … and ends where an uninterrupted run ends.
    fit(small, tmp_path / "whole", net=dict(hidden=[64, 64]), epochs=6, batch=16, lr_decay=1e-3,
        patience=100, progress=False)
    a = load_checkpoint(run / "checkpoint.pt")
    b = load_checkpoint(tmp_path / "whole" / "checkpoint.pt")
    for k in b["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=1e-6, atol=1e-7)
    assert [r["val_mse"] for r in a["history"]] == pytest.approx([r["val_mse"] for r in b["history"]])
    assert not list(run.glob(".*.tmp"))                      # no half-written files left behind


def test_resume_refuses_other_configuration_and_fresh_refuses_existing(small, tmp_path):
    fit(small, tmp_path / "r", net=TINY_NET, epochs=1, progress=False)
    with pytest.raises(BiolabError, match="batch differ") as e:
        fit(small, tmp_path / "r", net=TINY_NET, epochs=2, batch=7, progress=False)
    assert "\n" not in str(e.value)
    with pytest.raises(BiolabError, match="--resume"):
        fit(small, tmp_path / "r", net=TINY_NET, epochs=2, resume=False, progress=False)
    fit(small, tmp_path / "r", net=TINY_NET, epochs=2, progress=False)       # epochs may grow
    assert len(read_log(tmp_path / "r" / "log.csv")) == 2


def test_cosine_schedule_falls_to_zero_over_the_epochs_and_guards_resume(small, tmp_path):
    import math

    fit(small, tmp_path / "c", net=TINY_NET, epochs=4, batch=64, lr=2e-3, lr_schedule="cosine", patience=4,
        progress=False)
    log = read_log(tmp_path / "c" / "log.csv")
    # The log holds the step size after each epoch's last update: epoch e ends at (e + 1) / 4 of the run.
    expected = [2e-3 * 0.5 * (1 + math.cos(math.pi * (e + 1) / 4)) for e in range(4)]
    np.testing.assert_allclose([r["lr"] for r in log], expected, atol=1e-12)
    assert log[-1]["lr"] == 0.0
    with pytest.raises(BiolabError, match="lr_schedule differ"):
        fit(small, tmp_path / "c", net=TINY_NET, epochs=5, batch=64, lr=2e-3, progress=False)
    with pytest.raises(BiolabError, match="unknown step-size schedule 'step'"):
        fit(small, tmp_path / "d", net=TINY_NET, epochs=1, lr_schedule="step", progress=False)


def test_bad_input_is_one_line(small, tmp_path):
    bad = [dict(dataset_dir=tmp_path / "none"), dict(eye="middle"), dict(device="cuda:7") if
           not torch.cuda.is_available() else dict(device="tpu"), dict(device="nonsense"),
           dict(net=dict(depth=3)), dict(batch=0), dict(net=dict(activation="gelu"))]
    for kw in bad:
        args = dict(dataset_dir=small, out_dir=tmp_path / "x", progress=False, epochs=1) | kw
        with pytest.raises(BiolabError) as e:
            fit(**args)
        assert "\n" not in str(e.value)
    (tmp_path / "notzarr").mkdir()
    with pytest.raises(BiolabError, match="not a zarr dataset|format"):
        FoveationData(tmp_path / "notzarr")
    with pytest.raises(BiolabError, match="not a biolab model file"):
        (tmp_path / "junk.pt").write_bytes(b"junk")
        load_model(tmp_path / "junk.pt")
    with pytest.raises(BiolabError):
        save_model(tmp_path / "m.pt", torch.nn.Linear(2, 2))


def test_cli_train_and_errors(small, tmp_path):
    proc = run_biolab("train", "foveation", str(small), "-o", str(tmp_path / "out"), "--epochs", "2",
                      "--net", "hidden=8-4", "--batch", "64", cwd=tmp_path, env=ONE_THREAD)
    assert proc.returncode == 0, proc.stderr
    assert "best model:" in proc.stdout and len(read_log(tmp_path / "out" / "log.csv")) == 2
    lab = load_model(tmp_path / "out" / "model.pt").meta["config"]
    assert (lab["label_knee"], lab["lr"], lab["lr_decay"], lab["epochs"]) == (2.0, 3e-4, 1e-4, 2)   # --epochs wins
    proc = run_biolab("train", "foveation", str(small), "-o", str(tmp_path / "paper"), "--recipe", "paper",
                      "--epochs", "1", "--lr", "5e-3", "--net", "hidden=8-4", "--batch", "64", cwd=tmp_path, env=ONE_THREAD)
    assert proc.returncode == 0, proc.stderr
    paper = load_model(tmp_path / "paper" / "model.pt").meta["config"]
    assert (paper["label_knee"], paper["lr"], paper["lr_decay"]) == (0.0, 5e-3, DEFAULTS["lr_decay"])
    assert_one_line_error(run_biolab("train", "foveation", str(small), "-o", str(tmp_path / "out"),
                                     "--epochs", "3", cwd=tmp_path, env=ONE_THREAD), "--resume")
    assert_one_line_error(run_biolab("train", "foveation", str(tmp_path / "nope"), "-o",
                                     str(tmp_path / "o2"), cwd=tmp_path, env=ONE_THREAD), "no dataset")


def test_front_and_knee_travel_in_the_model_file_and_guard_resume(small, tmp_path):
    path = fit(small, tmp_path / "run", net=TINY_NET, epochs=3, batch=32, lr=3e-3, lr_decay=0,
               progress=False, front="red_on", label_knee=2.0)
    model = load_model(path)
    assert model.scaling == {"front": "red_on", "knee": 2.0, "bounded": False}
    assert model.net.config["in_features"] == 8                   # 24 RGB values → 8 opponents
    data = FoveationData(small)
    split = data.split(0)
    x = np.concatenate([data.read_chunk(i, r)[0] for i, r in enumerate(split.val)])
    y = np.concatenate([data.read_chunk(i, r)[1] for i, r in enumerate(split.val)])
    with torch.no_grad():
        squash = lambda v: 2.0 * torch.asinh(v / 2.0)
        mse = float(((squash(model(torch.from_numpy(x))) - squash(torch.from_numpy(y))) ** 2).mean())
    # from raw ONVs, in the compressed labels the network learns (degrees within the knee)
    assert mse == pytest.approx(model.meta["best"]["val_mse"], rel=1e-4)
    with pytest.raises(BiolabError, match="label_knee differ"):
        fit(small, tmp_path / "run", net=TINY_NET, epochs=4, batch=32, lr=3e-3, lr_decay=0,
            progress=False, front="red_on", label_knee=1.0)
    with pytest.raises(BiolabError, match="unknown input front"):
        fit(small, tmp_path / "other", net=TINY_NET, epochs=1, progress=False, front="blue")


def test_a_warm_start_begins_at_its_model_and_never_ends_worse(small, tmp_path):
    """``init_model``: the run starts from the model's weights and scaling (epoch 0 is its score on
    this split, recomputed here from raw ONVs), keeps its architecture, front and knee, ends no
    worse than it, and guards a resume by its digest."""
    start = load_model(fit(small, tmp_path / "a", net=TINY_NET, epochs=2, batch=32, lr=3e-3, lr_decay=0,
                           progress=False, front="red_on", label_knee=2.0))
    # a second dataset of the same kind: another seed's pairs (a DAgger round's new data)
    other = write_synthetic(tmp_path / "other", 400, features=24, chunk=50, noise_deg=0.1, seed=7)
    data = FoveationData(other)
    split = data.split(0)
    x = np.concatenate([data.read_chunk(i, r)[0] for i, r in enumerate(split.val)])
    y = np.concatenate([data.read_chunk(i, r)[1] for i, r in enumerate(split.val)])
    squash = lambda v: 2.0 * torch.asinh(v / 2.0)

    def score(model):
        with torch.no_grad():
            return float(((squash(model(torch.from_numpy(x))) - squash(torch.from_numpy(y))) ** 2).mean())

    # lr 0: no epoch moves the weights, so the model file is the start, bit for bit
    frozen = load_model(fit(other, tmp_path / "frozen", epochs=2, lr=0.0, progress=False, init_model=tmp_path / "a" / "model.pt"))
    assert frozen.digest == start.digest and frozen.scaling == start.scaling
    ckpt = load_checkpoint(tmp_path / "frozen" / "checkpoint.pt")
    assert ckpt["best"]["epoch"] == 0 and ckpt["best"]["val_mse"] == pytest.approx(score(start), rel=1e-4)
    assert ckpt["config"]["init_model_digest"] == start.digest and ckpt["config"]["net"]["hidden"] == [16, 8]
    tuned = load_model(fit(other, tmp_path / "tuned", epochs=4, batch=32, lr=3e-3, lr_decay=0, progress=False,
                           init_model=tmp_path / "a" / "model.pt"))
    assert tuned.scaling == start.scaling and score(tuned) <= score(start) * (1 + 1e-6)
    with pytest.raises(BiolabError, match="init_model_digest differ"):
        fit(other, tmp_path / "tuned", epochs=5, batch=32, lr=3e-3, lr_decay=0, progress=False)
    with pytest.raises(BiolabError, match="init_model fixes front"):
        fit(other, tmp_path / "x", epochs=1, progress=False, front="luminance", init_model=tmp_path / "a" / "model.pt")
    with pytest.raises(BiolabError, match="init_model fixes the network's hidden"):
        fit(other, tmp_path / "y", epochs=1, progress=False, net=dict(hidden=[4]), init_model=tmp_path / "a" / "model.pt")
