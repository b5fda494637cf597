"""The motor DNNs: teacher data (resume, determinism), network sizes, training, closed loop.

Trials here are short (a 0.1 s plan, 0.16 s in all) so the whole file runs in well under a
minute; the real settings are docs/motor_networks.md's.
"""

import mujoco
import numpy as np
import pytest
import zarr

from biolab import BiolabError
from biolab.cli import main
from biolab.control import (MOTOR_TONE, DesiredPolicy, MotorController, MotorFeatures, MinimumJerk, NetworkPolicy,
                            TeacherPolicy, motor_teacher, start_random_reach)
from biolab.data.motor import LAYOUT, MotorSynthConfig, synthesize_motor
from biolab.nets import reflex_dnn, voluntary_dnn
from biolab.train import MotorData, fit, fit_motor, load_model, read_log

CFG = MotorSynthConfig(complex="left_arm", seed=3, chunk=1, duration=0.1, settle=0.16, noise=0.02, push_share=1.0)


@pytest.fixture(scope="module")
def body():
    from biolab.body import build_body

    return build_body()


@pytest.fixture(scope="module")
def dataset(body, tmp_path_factory):
    path = tmp_path_factory.mktemp("motor") / "data"
    synthesize_motor(path, 3, CFG, progress=False, body=body)
    return path


def _arrays(path):
    g = zarr.open_group(str(path), mode="r")
    return {k: g[k][:g.attrs["n"]] for k in LAYOUT.arrays}


def test_features_sizes(body):
    arm, leg = MotorFeatures.of(body, "left_arm"), MotorFeatures.of(body, "right_leg")
    assert (arm.muscles, len(arm.joints), arm.voluntary_size, arm.voluntary_inputs, arm.reflex_size) == (63, 38, 148, 85, 126)
    assert (leg.muscles, len(leg.joints), leg.voluntary_size, leg.voluntary_inputs, leg.reflex_size) == (40, 14, 77, 37, 80)
    # MuJoCo's optimal fibre length: the muscle's force-length curve peaks there (FL(1) = 1).
    m = body.model
    i = arm.actuators[0]
    lr, prm = m.actuator_lengthrange[i], m.actuator_gainprm[i]
    L0 = arm.optimal_length[0]
    length_at_peak = lr[0] - prm[0] * L0 + L0     # MuJoCo: L = range0 + (len - lengthrange0) / L0
    gain = mujoco.mju_muscleGain(length_at_peak, 0.0, lr, m.actuator_acc0[i], prm[:9])
    gains = [mujoco.mju_muscleGain(length_at_peak + dl, 0.0, lr, m.actuator_acc0[i], prm[:9]) for dl in (-0.05 * L0, 0.05 * L0)]
    assert abs(gain) > max(abs(g) for g in gains)


def test_network_sizes():
    v, r = voluntary_dnn(85, 63), reflex_dnn(63)             # the left arm's
    assert v.config["hidden"] == (300,) * 6 and r.config["hidden"] == (100,) * 4
    assert v.num_parameters == (85 * 300 + 300) + 5 * (300 * 300 + 300) + (300 * 63 + 63) == 496_263
    assert r.num_parameters == (126 * 100 + 100) + 3 * (100 * 100 + 100) + (100 * 63 + 63) == 49_363
    assert voluntary_dnn(37, 40).num_parameters == 474_940 and reflex_dnn(40).num_parameters == 42_440   # right leg
    import torch

    assert v(torch.zeros(5, 85)).shape == (5, 63) and r(torch.zeros(5, 126)).shape == (5, 63)


def test_dataset_contents(dataset):
    a = _arrays(dataset)
    attrs = dict(zarr.open_group(str(dataset)).attrs)
    f = attrs["features"]
    assert attrs["format"] == "biolab.motor/5" and attrs["n"] == 3
    assert a["voluntary"].shape == (3, 80, 148) and a["reflex"].shape == (3, 80, 126)
    assert a["delta"].shape == a["desired"].shape == (3, 80, 63)
    assert f["dofs"] == 38 and f["factor_every"] == 2 and f["factor_steps"] == 40
    assert a["torque"].shape == (3, 40, 38) and a["factor"].shape == (3, 40, 38, 64)
    assert a["limits"].shape == (3, 40, 38, 38)
    assert a["desired"].min() >= -1e-6 and a["desired"].max() <= 1 + 1e-6
    assert f["hold_step"] == 50
    # The discrepancy at step 0 is zero (the plan starts at the effector) and the activations column
    # is the current activation; reflex inputs are zero before the hold, and stretch during it.
    np.testing.assert_allclose(a["voluntary"][:, 0, :3], 0, atol=1e-6)
    assert np.all(a["reflex"][:, :50] == 0) and np.abs(a["reflex"][:, 51:]).max() > 0
    act = a["voluntary"][:, :, -63:]
    assert act.min() >= 0 and act.max() <= 1
    # The label is the teacher's clean change; the executed one had noise on top, so the next
    # step's activation differs from act + label, but not by more than the noise allows.
    gap = act[:, 1:] - (act[:, :-1] + a["delta"][:, :-1])
    assert 0 < np.abs(gap).mean() < 0.05
    assert np.all(np.linalg.norm(a["push"], axis=1) >= 5.0)       # push_share = 1


def _objective_gradient(factor, limits, a, w, rest):
    """The gradient of ``min_{μ ≥ 0} ‖C a − d + B μ‖² + w ‖a − a_rest‖²`` (μ by SciPy's NNLS)."""
    from scipy.optimize import nnls

    C, d = factor[..., :-1].astype(np.float64), factor[..., -1].astype(np.float64)
    r = np.einsum("...ij,...j->...i", C, a) - d
    flat_r, flat_B = r.reshape(-1, r.shape[-1]), limits.reshape(-1, *limits.shape[-2:]).astype(np.float64)
    for i in range(len(flat_r)):
        used = np.flatnonzero(np.abs(flat_B[i]).sum(0))
        if used.size:
            width = used[-1] + 1
            mu = nnls(flat_B[i][:, :width], -flat_r[i])[0]
            flat_r[i] = flat_r[i] + flat_B[i][:, :width] @ mu
    return 2 * np.einsum("...ji,...j->...i", C, flat_r.reshape(r.shape)) + 2 * w * (a - rest)


def test_recorded_problem_is_the_one_the_labels_solve(dataset):
    """The labels (the teacher's desired activations) minimise the recorded objective
    ``min_{μ ≥ 0} ‖C a − d + B μ‖² + w ‖a − a_rest‖²`` over [0, 1]: its projected gradient
    vanishes at them. The
    same check against the next step's labels fails by orders of magnitude, so the factor is
    recorded at the step it belongs to."""
    a, attrs = _arrays(dataset), dict(zarr.open_group(str(dataset)).attrs)
    w, rest = attrs["teacher_effort_weight"], attrs["teacher_tone"]
    assert (w, rest) == (1e-4, MOTOR_TONE)
    factor, limits, labels = a["factor"], a["limits"], a["desired"][:, ::2].astype(np.float64)
    assert np.abs(limits).sum(-2).any(-1).mean() > 0.2          # the reaches press joint limits

    def kkt(y, f, B):
        g = _objective_gradient(f, B, y, w, rest)
        g = np.where(((y <= 1e-6) & (g > 0)) | ((y >= 1 - 1e-6) & (g < 0)), 0.0, g)   # a bound holds it
        scale = np.linalg.norm(_objective_gradient(f, B, np.full_like(y, rest), w, rest), axis=-1)
        return np.linalg.norm(g, axis=-1) / scale

    here = kkt(labels[:, :-1], factor[:, :-1], limits[:, :-1])
    next_step = kkt(labels[:, 1:], factor[:, :-1], limits[:, :-1])
    assert np.median(here) < 1e-5 and np.percentile(here, 90) < 1e-3, (np.median(here), np.percentile(here, 90))
    assert np.median(next_step) > 1e-2
    # d is the torque in the factor's metric: a zero torque would make d zero.
    assert np.abs(a["torque"]).max() > 0.1 and np.all(np.isfinite(factor))


def test_coordination_dnn_learns_the_objective(body, dataset, tmp_path):
    """Trained on the relative objective alone (no labels), the coordination DNN's activations, in (0, 1),
    come to score far better on the steps it is trained on than the constant tone (which scores
    1: the objective is relative to it). (Two short
    training trials are too few to generalise to the third, so the best model by validation is
    an early one: docs/motor_networks.md measures generalisation at scale.)"""
    import torch

    relative = {"loss": "relative"}
    path = fit(dataset, tmp_path / "c", eye="coordination", coordination_options=relative, net={"hidden": [64, 64]},
               epochs=40, batch=20, val_fraction=0.34, patience=40, lr=3e-3, progress=False)
    model = load_model(path)
    assert model.bounded and model.meta["eye"] == "coordination"
    data = MotorData(dataset, "coordination", options=relative)
    split = data.split(0, 0.34)
    x, y, f, B, H = (np.concatenate(v) for v in zip(*(data.read_chunk(i, r) for i, r in enumerate(split.train) if r.size)))
    assert x.shape == (80, 114) and y.shape == (80, 63) and f.shape == (80, 38, 64) and B.shape == (80, 38, 38)
    assert H.shape == (80, 3, 38)
    with torch.no_grad():
        a = model(torch.from_numpy(x))
    assert 0 < a.min() and a.max() < 1
    f, B, H = torch.from_numpy(f), torch.from_numpy(B), torch.from_numpy(H)
    tone = torch.full_like(a, MOTOR_TONE)
    # The objective is the static optimisation's relative to the tone's, sample by sample.
    np.testing.assert_allclose(data.objective(tone, None, f, B, H).numpy(), 1.0, rtol=1e-6)
    np.testing.assert_allclose(data.objective(a, None, f, B, H).numpy(),
                               (data.static_objective(a, f, B) / data.static_objective(tone, f, B)).numpy(), rtol=1e-6)
    teacher = float(data.objective(torch.from_numpy(y), None, f, B, H).mean())
    # With a task weight β the effector's share of the residual, ‖H s‖², counts 1 + β times.
    from biolab.train.motor import limit_forces

    heavy = MotorData(dataset, "coordination", options={**relative, "task_weight": 10.0})
    r = torch.einsum("nij,nj->ni", f[..., :-1], a) - f[..., -1]
    cut, mu = limit_forces(B, r)
    hand = (torch.einsum("nij,nj->ni", H, r + torch.einsum("nij,nj->ni", cut, mu)) ** 2).sum(-1)
    assert float(hand.min()) > 0
    np.testing.assert_allclose(heavy.static_objective(a, f, B, H).numpy(),
                               (data.static_objective(a, f, B) + 10.0 * hand).numpy(), rtol=1e-5)
    np.testing.assert_allclose(heavy.objective(tone, None, f, B, H).numpy(), 1.0, rtol=1e-6)
    log = read_log(tmp_path / "c" / "log.csv")
    assert teacher < log[-1]["train_loss"] < 0.3 < log[0]["train_loss"], (teacher, log[-1]["train_loss"])
    assert abs(model.meta["best"]["val_mse"] - min(r["val_mse"] for r in log)) < 1e-9
    alone = fit_motor(dataset, tmp_path / "alone", voluntary=False, coordination=True, epochs=1, batch=64,
                      val_fraction=0.34, net={"hidden": [16]}, progress=False)
    assert list(alone) == ["coordination"] and not (tmp_path / "alone" / "voluntary").exists()
    with pytest.raises(BiolabError, match="nothing to train"):
        fit_motor(dataset, tmp_path / "none", voluntary=False)
    with pytest.raises(BiolabError, match="no label knee"):
        fit(dataset, tmp_path / "k", eye="coordination", label_knee=0.1, epochs=1, val_fraction=0.34, progress=False)


def test_the_log_loss_scores_the_geometric_mean_of_the_relative_objective(dataset, tmp_path):
    """With ``loss`` ``"log"`` (the default) each step adds the logarithm of its relative objective; the
    validation figure, recomputed here from the best model on the validation trials, is the
    geometric mean of the relative objective, and training drives it far below the tone's 1."""
    import torch

    path = fit(dataset, tmp_path / "log", eye="coordination", net={"hidden": [64, 64]},
               epochs=20, batch=20, val_fraction=0.34, patience=20, lr=3e-3, progress=False)
    model = load_model(path)
    assert model.meta["config"]["coordination_options"] == {"paced": False, "task_weight": 0.0, "loss": "log"}
    plain, data = MotorData(dataset, "coordination", options={"loss": "relative"}), MotorData(dataset, "coordination")
    split = data.split(0, 0.34)

    x, y, f, B, H = (torch.from_numpy(np.concatenate(v))
                     for v in zip(*(data.read_chunk(i, r) for i, r in enumerate(split.val) if r.size)))
    with torch.no_grad():
        a = model(x)
    relative = plain.objective(a, None, f, B, H)
    np.testing.assert_allclose(data.objective(a, None, f, B, H).numpy(), relative.log().numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(model.meta["best"]["val_mse"], float(relative.log().mean().exp()), rtol=1e-5)
    log = read_log(tmp_path / "log" / "log.csv")
    assert log[-1]["train_loss"] < np.log(0.3) < log[0]["train_loss"], (log[0]["train_loss"], log[-1]["train_loss"])
    # A run checkpointed before the option existed trained on the relative loss: it resumes as
    # that, and not as the log loss that is now the default.
    from biolab.train.checkpoint import load_checkpoint, save_checkpoint

    kw = dict(eye="coordination", net={"hidden": [16]}, epochs=1, batch=64, val_fraction=0.34, progress=False)
    fit(dataset, tmp_path / "old", coordination_options={"loss": "relative"}, **kw)
    state = load_checkpoint(tmp_path / "old" / "checkpoint.pt")
    del state["config"]["coordination_options"]["loss"]
    save_checkpoint(tmp_path / "old" / "checkpoint.pt", {k: v for k, v in state.items() if k != "format"})
    with pytest.raises(BiolabError, match="coordination_options differ"):
        fit(dataset, tmp_path / "old", resume=True, **{**kw, "epochs": 2})
    fit(dataset, tmp_path / "old", coordination_options={"loss": "relative"}, resume=True, **{**kw, "epochs": 2})
    assert len(read_log(tmp_path / "old" / "log.csv")) == 2


def test_a_voluntary_dnn_trained_on_the_objective_meets_the_demand_from_plan_and_state(dataset, tmp_path):
    """With ``objective`` the voluntary DNN reads its own inputs (plan and state, no torque) at the
    steps that recorded the problem and is trained on the coordination DNN's log objective: its
    activations, in (0, 1), come to score far better than the tone on the steps it trains on."""
    import torch

    path = fit(dataset, tmp_path / "vo", eye="voluntary", objective=True, net={"hidden": [64, 64]},
               epochs=20, batch=20, val_fraction=0.34, patience=20, lr=3e-3, progress=False)
    model = load_model(path)
    assert model.bounded and model.meta["eye"] == "voluntary" and model.meta["config"]["objective"]
    assert model.meta["config"]["coordination_options"] is None
    data, plain = MotorData(dataset, "voluntary", objective=True), MotorData(dataset, "voluntary")
    assert data.title == "left_arm voluntary (objective)" and data.bounded and not plain.bounded
    x, y, f, B, H = data.read_chunk(0)
    g = zarr.open_group(str(dataset), mode="r")
    every = g.attrs["features"]["factor_every"]
    # The inputs are the imitation network's, at every E-th step; the problem is the coordination DNN's.
    np.testing.assert_array_equal(x, plain.read_chunk(0)[0][::every])
    np.testing.assert_array_equal(f, MotorData(dataset, "coordination").read_chunk(0)[2])
    assert x.shape[1] == model.in_mean.shape[0] == 85
    log = read_log(tmp_path / "vo" / "log.csv")
    assert log[-1]["train_loss"] < np.log(0.3) < log[0]["train_loss"], (log[0]["train_loss"], log[-1]["train_loss"])
    with torch.no_grad():
        a = model(torch.from_numpy(x))
    assert 0 < a.min() and a.max() < 1
    # The same run resumes; the imitation network in its folder is another configuration.
    fit(dataset, tmp_path / "vo", eye="voluntary", objective=True, net={"hidden": [64, 64]},
        epochs=21, batch=20, val_fraction=0.34, patience=20, lr=3e-3, progress=False)
    assert len(read_log(tmp_path / "vo" / "log.csv")) == 21
    with pytest.raises(BiolabError, match="objective differ"):
        fit(dataset, tmp_path / "vo", eye="voluntary", net={"hidden": [64, 64]}, epochs=22, batch=20,
            val_fraction=0.34, patience=20, lr=3e-3, progress=False)
    for part, message in (("reflex", "give the voluntary model"), ("coordination", "is always trained on it")):
        with pytest.raises(BiolabError, match=message):
            MotorData(dataset, part, objective=True)
    with pytest.raises(BiolabError, match="do not ask for the coordination DNN alone"):
        fit_motor(dataset, tmp_path / "w", voluntary=False, coordination=True, voluntary_objective=True)


def test_a_reflex_trained_on_the_objective_lowers_the_hold_objective_of_its_voluntary_dnn(dataset, tmp_path):
    """``fit_motor(voluntary_objective=True)`` trains the reflex on the same objective: its samples are
    the hold's recorded problems, with the strains of those steps as inputs and the frozen voluntary
    DNN's activations beside them; the loss is that of ``clip(voluntary + reflex, 0, 1)``, and
    training drives it below the voluntary DNN's own on the same steps."""
    import torch

    paths = fit_motor(dataset, tmp_path / "both", voluntary_objective=True, epochs=1, batch=64, val_fraction=0.34,
                      net={"hidden": [16]}, progress=False)
    voluntary = load_model(paths["voluntary"])
    assert voluntary.meta["config"]["objective"] and load_model(paths["reflex"]).meta["config"]["objective"]
    reflex = fit(dataset, tmp_path / "reflex", eye="reflex", base_model=paths["voluntary"], objective=True,
                 net={"hidden": [32, 32]}, epochs=30, batch=16, val_fraction=0.34, patience=30, lr=3e-3, progress=False)
    model = load_model(reflex)
    assert model.meta["config"]["objective"] and not model.bounded
    assert model.meta["config"]["base_model"] == str(paths["voluntary"].resolve())
    data = MotorData(dataset, "reflex", base_model=voluntary, objective=True)
    plain = MotorData(dataset, "reflex", base_model=voluntary)
    assert data.title == "left_arm reflex (objective)" and not data.bounded
    g = zarr.open_group(str(dataset), mode="r")
    f_ = g.attrs["features"]
    every, hold, k0 = f_["factor_every"], f_["hold_step"], data.first_problem
    assert k0 * every >= hold > (k0 - 1) * every and data.samples_per_row == f_["factor_steps"] - k0
    x, y, f, B, H, base = data.read_chunk(0)
    # The inputs are the reflex's at the hold's recorded problems, the base the voluntary DNN's activations there.
    hold_inputs = plain.read_chunk(0)[0].reshape(-1, f_["steps"] - hold, x.shape[1])
    np.testing.assert_array_equal(x, hold_inputs[:, k0 * every - hold::every].reshape(-1, x.shape[1]))
    v = MotorData(dataset, "voluntary").read_chunk(0)[0].reshape(-1, f_["steps"], voluntary.in_mean.shape[0])
    with torch.no_grad():
        np.testing.assert_allclose(base, voluntary(torch.from_numpy(
            np.ascontiguousarray(v[:, k0 * every::every].reshape(-1, v.shape[-1])))).numpy(), rtol=1e-6)
    coordination = MotorData(dataset, "coordination").read_chunk(0)[2]
    np.testing.assert_array_equal(f, coordination.reshape(-1, f_["factor_steps"], *f.shape[1:])[:, k0:].reshape(f.shape))
    # The objective of an adjustment is that of the activations it leads to, clipped to [0, 1].
    zero = torch.zeros(len(x), data.num_outputs)
    t = [torch.from_numpy(a) for a in (f, B, H, base)]
    np.testing.assert_allclose(data.objective(zero, None, *t).numpy(),
                               MotorData(dataset, "voluntary", objective=True).objective(t[3], None, *t[:3]).numpy(), rtol=1e-6)
    np.testing.assert_allclose(data.objective(torch.full_like(zero, -2.0), None, *t).numpy(),
                               data.objective(-t[3], None, *t).numpy(), rtol=1e-6)
    # Trained, the reflex lowers the hold's objective below the voluntary DNN's own, on every chunk's steps.
    before, after = [], []
    for i in range(data.num_chunks):
        x, y, *t = (torch.from_numpy(a) for a in data.read_chunk(i))
        with torch.no_grad():
            before.append(data.objective(torch.zeros_like(y), None, *t))
            after.append(data.objective(model(x), None, *t))
    before, after = float(torch.cat(before).mean()), float(torch.cat(after).mean())
    assert after < before - 0.1, (before, after)
    with pytest.raises(BiolabError, match="objective differ"):
        fit(dataset, tmp_path / "reflex", eye="reflex", base_model=paths["voluntary"], net={"hidden": [32, 32]},
            epochs=31, batch=16, val_fraction=0.34, patience=30, lr=3e-3, progress=False, resume=True)


def test_a_reflex_on_the_objective_starts_from_no_adjustment_and_keeps_it_unless_an_epoch_does_better(dataset, tmp_path):
    """The objective reflex's output layer and output mean start at zero, the zero network is epoch
    0 of the run, and an epoch that does no better (here: step size 0) leaves it the model file;
    a run checkpointed before ``zero_output`` existed still resumes; bounded outputs refuse it."""
    import torch

    from biolab.train.checkpoint import load_checkpoint, save_checkpoint

    voluntary = fit(dataset, tmp_path / "v", eye="voluntary", objective=True, net={"hidden": [16]}, epochs=1,
                    batch=64, val_fraction=0.34, progress=False)
    reflex = fit(dataset, tmp_path / "r", eye="reflex", base_model=voluntary, objective=True, net={"hidden": [16]},
                 epochs=1, batch=64, val_fraction=0.34, lr=0.0, progress=False)
    model = load_model(reflex)
    assert model.meta["config"]["net"]["zero_output"] and model.meta["best"]["epoch"] == 0
    data = MotorData(dataset, "reflex", base_model=load_model(voluntary), objective=True)
    x = torch.from_numpy(data.read_chunk(0)[0])
    with torch.no_grad():
        assert torch.count_nonzero(model(x)) == 0
    assert torch.count_nonzero(model.out_mean) == 0 and (model.out_scale > 0).all()
    log = (tmp_path / "r" / "log.csv").read_text().splitlines()
    assert len(log) == 2 and log[1].split(",")[4] == "False"
    # a network fitted to labels starts as before, and so does a run recorded without the key
    assert not load_model(voluntary).meta["config"]["net"]["zero_output"]
    ckpt = load_checkpoint(tmp_path / "v" / "checkpoint.pt")
    del ckpt["config"]["net"]["zero_output"]
    save_checkpoint(tmp_path / "v" / "checkpoint.pt", ckpt)
    fit(dataset, tmp_path / "v", eye="voluntary", objective=True, net={"hidden": [16]}, epochs=2, batch=64,
        val_fraction=0.34, progress=False, resume=True)
    assert len((tmp_path / "v" / "log.csv").read_text().splitlines()) == 3
    with pytest.raises(BiolabError, match="bounded .* zero_output=False"):   # a logistic of 0 is 0.5
        fit(dataset, tmp_path / "vz", eye="voluntary", objective=True, net={"hidden": [16], "zero_output": True},
            epochs=1, batch=64, val_fraction=0.34, progress=False)
    # the reflex records its voluntary DNN's weights; the policy refuses it beside another one
    from biolab.control import NetworkPolicy

    assert model.meta["config"]["base_model_digest"] == data.base_model.digest
    NetworkPolicy(data.base_model, model)
    with pytest.raises(BiolabError, match="trained beside another voluntary DNN"):
        NetworkPolicy(load_model(fit(dataset, tmp_path / "v1", eye="voluntary", objective=True, net={"hidden": [16]},
                                     epochs=1, batch=64, val_fraction=0.34, seed=1, progress=False)), model)


def test_a_paced_coordination_dnn_chooses_within_one_step_of_activation_dynamics(body, dataset, tmp_path):
    """A paced coordination DNN reads the current activations and gives the next step's within
    the reach of MuJoCo's activation dynamics; there the teacher's bounded activations are the
    objective's optimum, which the network approaches from above and never beats."""
    import torch

    from biolab.nets import step_reach

    paced = {"paced": True, "loss": "relative"}
    path = fit(dataset, tmp_path / "p", eye="coordination", coordination_options=paced,
               net={"hidden": [64, 64]}, epochs=40,
               batch=20, val_fraction=0.34, patience=40, lr=3e-3, progress=False)
    model = load_model(path)
    assert model.pace is not None and model.bounded and model.meta["config"]["coordination_options"]["paced"]
    data = MotorData(dataset, "coordination", options=paced)
    x, y, f, B, H = (np.concatenate(v) for v in zip(*(data.read_chunk(i) for i in range(data.n))))
    stored = _arrays(dataset)
    act = stored["voluntary"][:, ::2, -63:].reshape(-1, 63)
    assert x.shape == (120, 177) and np.array_equal(x[:, -63:], act)
    np.testing.assert_array_equal(y, act + stored["delta"][:, ::2].reshape(-1, 63))
    # The reach is MuJoCo's own: no control and full control through mju_muscleDynamics.
    g = body.group("left_arm")
    prm = body.model.actuator_dynprm[g.actuators, :3]
    dt = body.model.opt.timestep
    some = act[:4].astype(np.float64)
    lo, hi = (v.numpy() for v in step_reach(torch.from_numpy(some), model.pace))
    for ctrl, bound in ((0.0, lo), (1.0, hi)):
        want = [[a + dt * mujoco.mju_muscleDynamics(ctrl, a, q) for a, q in zip(row, prm)] for row in some]
        np.testing.assert_allclose(bound, want, rtol=1e-12)
    # Training redraws the current activations of about half the samples, nothing else.
    arrays = (x, y, f, B, H)
    x2, *rest = data.perturb(arrays, np.random.default_rng(0))
    redrawn = (x2[:, -63:] != x[:, -63:]).any(1)
    assert 0.3 < redrawn.mean() < 0.7 and x2[:, -63:].min() >= 0 and x2[:, -63:].max() <= 1
    assert np.array_equal(x2[:, :-63], x[:, :-63]) and all(a is b for a, b in zip(rest, arrays[1:]))
    assert np.array_equal(data.perturb(arrays, np.random.default_rng(0))[0], x2)
    assert MotorData(dataset, "coordination").perturb(arrays, np.random.default_rng(0)) is arrays
    with torch.no_grad():
        a = model(torch.from_numpy(x))
    lo, hi = step_reach(torch.from_numpy(x[:, -63:]), model.pace)
    assert bool(((lo <= a) & (a <= hi)).all()) and bool((hi - lo).min() > 0)
    # The teacher solved the same objective within the same reach: the network cannot do better.
    f, B, H = torch.from_numpy(f), torch.from_numpy(B), torch.from_numpy(H)
    net, teacher = data.objective(a, None, f, B, H), data.objective(torch.from_numpy(y), None, f, B, H)
    assert bool((net >= teacher - 1e-4).all())
    log = read_log(tmp_path / "p" / "log.csv")
    assert float(teacher.mean()) < log[-1]["train_loss"] < 0.5 * log[0]["train_loss"], log[-1]["train_loss"]
    # In closed loop its activations are commanded as given: the controller's clip has nothing to cut.
    from biolab.control import CoordinationPolicy

    policy, chosen = CoordinationPolicy(model, motor_teacher(body, "left_arm")), []

    def spy(controller, d, reference):
        delta = policy(controller, d, reference)
        chosen.append(d.act[controller.features.actadr] + delta)
        return delta

    spy.reset = policy.reset
    controller = MotorController(body.model, MotorFeatures.of(body, "left_arm"), spy, 0.1)
    d = body.data
    mujoco.mj_resetData(body.model, d)
    controller.reset(d, stored["target"][0].astype(float))
    for _ in range(5):
        np.testing.assert_allclose(controller.step(d), chosen[-1], rtol=0, atol=1e-6)
    with pytest.raises(BiolabError, match=r"only the coordination DNN takes coordination options \(paced\), not the voluntary"):
        fit(dataset, tmp_path / "w", eye="voluntary", coordination_options={"paced": True}, epochs=1,
            val_fraction=0.34, progress=False)
    with pytest.raises(BiolabError, match="coordination options apply to the coordination DNN"):
        fit_motor(dataset, tmp_path / "w2", coordination_options={"paced": True})
    for wrong, message in (({"pace": True}, "unknown coordination option"), ({"task_weight": -1}, "must be >= 0"),
                           ({"loss": "mse"}, "loss 'mse' is not one of relative, log")):
        with pytest.raises(BiolabError, match=message):
            MotorData(dataset, "coordination", options=wrong)


def test_limit_forces_push_and_never_pull(dataset):
    """:func:`~biolab.train.motor.limit_forces` is SciPy's NNLS on the recorded steps, and a limit
    cancels a residual it can push against but not one it would have to pull."""
    import torch
    from scipy.optimize import nnls

    from biolab.train.motor import limit_forces

    a = _arrays(dataset)
    C, d = a["factor"][..., :-1].reshape(-1, 38, 63), a["factor"][..., -1].reshape(-1, 38)
    B = a["limits"].reshape(-1, 38, 38).astype(np.float64)
    act = np.random.default_rng(0).uniform(0, 1, (len(C), 63))
    r = np.einsum("nij,nj->ni", C, act) - d
    cut, mu = limit_forces(torch.from_numpy(B), torch.from_numpy(r))
    got = np.sum((r + np.einsum("nij,nj->ni", cut.numpy(), mu.numpy())) ** 2, axis=-1)
    want = np.array([nnls(b[:, :cut.shape[-1]], -x)[1] ** 2 for b, x in zip(B, r)])
    pressed = np.abs(B).sum(-2).any(-1)
    assert pressed.sum() >= 20 and mu.min() >= 0
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9)
    # At random activations some pressed limits take part of the residual, others would have to pull.
    took = want[pressed] < np.sum(r[pressed] ** 2, axis=-1) * (1 - 1e-9)
    assert 0 < took.sum() < pressed.sum(), (took.sum(), pressed.sum())
    b = torch.zeros(1, 3, 3, dtype=torch.float64)
    b[0, 0, 0] = 2.0
    for residual, left in (([-1.0, 1.0, 0.0], 1.0), ([1.0, 1.0, 0.0], 2.0)):
        cut, mu = limit_forces(b, torch.tensor([residual], dtype=torch.float64))
        assert float(((torch.tensor(residual) + cut[0] @ mu[0]) ** 2).sum()) == pytest.approx(left)


def test_an_older_format_is_refused_with_the_command_that_makes_a_new_one(dataset, tmp_path):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(dataset, old)
    zarr.open_group(str(old)).attrs["format"] = "biolab.motor/3"
    with pytest.raises(BiolabError, match=r"expected 'biolab.motor/5'; make one with `biolab synth motor"):
        fit(old, tmp_path / "run", eye="coordination", epochs=1, progress=False)


def test_resume_and_extend_equal_one_run(body, dataset, tmp_path):
    part = tmp_path / "part"
    synthesize_motor(part, 1, CFG, progress=False, body=body)
    assert zarr.open_group(str(part)).attrs["n"] == 1
    synthesize_motor(part, 3, CFG, progress=False, body=body)      # resumes at chunk 1
    a, b = _arrays(dataset), _arrays(part)
    for k in LAYOUT.arrays:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    with pytest.raises(BiolabError, match="noise"):
        synthesize_motor(part, 3, MotorSynthConfig(**{**CFG.to_dict(), "noise": 0.05}), progress=False, body=body)


def test_the_teachers_task_law_is_a_setting_of_the_dataset(body, dataset, tmp_path):
    """``omega`` poses the teacher's task law (and so the recorded demand) stiffer: the same trials
    (same seed, starts and targets) ask for other torques once the hand is off its plan, the
    dataset records the law, and a dataset of another law is not extended with it."""
    clean = {**CFG.to_dict(), "noise": 0.0, "push_share": 0.0}
    del clean["omega"], clean["problem_omega"]
    for omega in (10.0, 40.0):
        synthesize_motor(tmp_path / f"w{omega:g}", 3, MotorSynthConfig(**clean, omega=omega), progress=False, body=body)
    a, b = _arrays(tmp_path / "w10"), _arrays(tmp_path / "w40")
    g = zarr.open_group(str(tmp_path / "w40"), mode="r")
    assert g.attrs["teacher_omega"] == 40.0 and zarr.open_group(str(dataset), mode="r").attrs["teacher_omega"] == 10.0
    np.testing.assert_array_equal(a["target"], b["target"])
    np.testing.assert_array_equal(a["start"], b["start"])
    # A reach starts at rest on its plan: no error for the law to correct, the same first demand.
    np.testing.assert_allclose(a["torque"][:, 0], b["torque"][:, 0], rtol=1e-5, atol=1e-5)
    later = np.abs(a["torque"][:, 1:] - b["torque"][:, 1:]).max(axis=(1, 2))
    assert np.all(later > 1e-2 * np.abs(a["torque"]).max()), later
    with pytest.raises(BiolabError, match="teacher_omega"):
        synthesize_motor(tmp_path / "w40", 4, MotorSynthConfig(**clean), progress=False, body=body)
    # ``problem_omega``: the ω 10 teacher's trials, labels and states, with the problem posed at 40.
    synthesize_motor(tmp_path / "p40", 3, MotorSynthConfig(**clean, problem_omega=40.0), progress=False, body=body)
    p = _arrays(tmp_path / "p40")
    assert zarr.open_group(str(tmp_path / "p40"), mode="r").attrs["problem_omega"] == 40.0
    for k in ("voluntary", "reflex", "delta", "desired", "final_error"):
        np.testing.assert_array_equal(p[k], a[k], err_msg=k)
    np.testing.assert_allclose(p["torque"][:, 0], a["torque"][:, 0], rtol=1e-5, atol=1e-5)
    assert np.all(np.abs(p["torque"][:, 1:] - a["torque"][:, 1:]).max(axis=(1, 2)) > 1e-2 * np.abs(a["torque"]).max())
    # A dataset made before the settings existed was made at 10/s: it extends as such, not at 40.
    import shutil

    shutil.copytree(tmp_path / "w10", tmp_path / "old")
    old = zarr.open_group(str(tmp_path / "old"), mode="r+")
    for k in ("teacher_omega", "problem_omega"):
        del old.attrs[k]
    with pytest.raises(BiolabError, match="problem_omega=10.0, not 40.0"):
        synthesize_motor(tmp_path / "old", 4, MotorSynthConfig(**clean, problem_omega=40.0), progress=False, body=body)
    synthesize_motor(tmp_path / "old", 4, MotorSynthConfig(**clean), progress=False, body=body)
    assert zarr.open_group(str(tmp_path / "old"), mode="r").attrs["n"] == 4
    with pytest.raises(BiolabError, match="omega=60 is out of range"):
        MotorSynthConfig(complex="neck", omega=60)


@pytest.mark.slow
def test_ray_two_workers_equal_one_process(dataset, tmp_path):
    import os
    import sys

    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(sys.path)}})
    try:
        out = synthesize_motor(tmp_path / "ray", 3, CFG, progress=False, ray_address="local", workers=2)
    finally:
        ray.shutdown()
    a, b = _arrays(dataset), _arrays(out)
    for k in LAYOUT.arrays:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert zarr.open_group(str(out)).attrs["n"] == 3


NECK = MotorSynthConfig(complex="neck", seed=4, chunk=2, duration=0.1, settle=0.16, push_share=0.5)


@pytest.fixture(scope="module")
def neck_dataset(body, tmp_path_factory):
    path = tmp_path_factory.mktemp("neck") / "data"
    synthesize_motor(path, 3, NECK, progress=False, body=body)
    return path


def test_an_unknown_complex_is_refused_with_the_choices(capsys, tmp_path):
    assert main(["synth", "motor", "--complex", "tail", "--n", "1", "-o", str(tmp_path / "x")]) == 2
    assert "left_arm, right_arm, left_leg, right_leg, neck" in capsys.readouterr().err


def test_the_command_line_sets_the_plans_duration_and_the_trials_length(dataset, tmp_path, capsys):
    """``--duration`` and ``--settle`` reach the dataset: the CLI with CFG's settings makes CFG's first
    trial to the bit, its hold starting where the 0.1 s plan ends; an impossible pair is refused in one line."""
    out = tmp_path / "short"
    args = ["synth", "motor", "--complex", "left_arm", "--n", "1", "-o", str(out), "--seed", str(CFG.seed),
            "--chunk", "1", "--noise", str(CFG.noise), "--push-share", str(CFG.push_share)]
    assert main(args + ["--duration", "0.1", "--settle", "0.16"]) == 0
    g = zarr.open_group(str(out), mode="r")
    assert (g.attrs["duration_s"], g.attrs["settle_s"], g.attrs["features"]["hold_step"]) == (0.1, 0.16, 50)
    got, want = _arrays(out), _arrays(dataset)
    for k in LAYOUT.arrays:
        np.testing.assert_array_equal(got[k][0], want[k][0], err_msg=k)
    capsys.readouterr()
    assert main(args[:7] + [str(tmp_path / "bad"), "--duration", "0.3", "--settle", "0.2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "settle" in err and "0.2" in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "bad").exists()

def test_reaches_of_two_durations_merge_the_hold_from_the_later_plans_end(body, dataset, tmp_path):
    """Datasets of reaches of different plan durations merge into one (a network for both kinds
    of reach): rows one after another, the hold, which the reflex trains on, from the longer
    plan's end; datasets of other trial lengths do not merge."""
    from biolab.data import store
    from biolab.train.motor import MotorData

    short = synthesize_motor(tmp_path / "short", 2, MotorSynthConfig(**{**CFG.to_dict(), "duration": 0.06}),
                             progress=False, body=body)
    assert zarr.open_group(str(short), mode="r").attrs["features"]["hold_step"] == 30
    out = store.merge([short, dataset], tmp_path / "both", LAYOUT, progress=False)
    g = zarr.open_group(str(out), mode="r")
    assert g.attrs["n"] == 5 and g.attrs["features"]["hold_step"] == 50
    assert [s["attrs"]["duration_s"] for s in g.attrs["sources"]] == [0.06, 0.1]
    np.testing.assert_array_equal(g["desired"][:], np.concatenate([_arrays(short)["desired"], _arrays(dataset)["desired"]]))
    assert MotorData(out, "reflex").first_step == 50 and MotorData(out, "voluntary").first_step == 0
    longer = synthesize_motor(tmp_path / "longer", 2, MotorSynthConfig(**{**CFG.to_dict(), "settle": 0.2}),
                              progress=False, body=body)
    with pytest.raises(BiolabError, match="only datasets of the same complex and sizes merge"):
        store.merge([dataset, longer], tmp_path / "no", LAYOUT, progress=False)


def test_neck_data_are_head_turns_a_session_per_chunk(body, neck_dataset, tmp_path):
    """Neck trials: head turns to gaze directions in the neck's range, one session per chunk (its
    first turn from the upright head, each next from where the last ended), the orientation
    features against MuJoCo's kinematics of the recorded joint angles, the recorded problem the
    one the labels solve, and resume equal to one run."""
    from biolab.control import look_rotation
    from biolab.control.head import FORWARD_LOCAL, HEAD_FLOOR, UP_LOCAL, gaze_angles, upright_forward
    from biolab.control.teacher import rotation_error

    a, attrs = _arrays(neck_dataset), dict(zarr.open_group(str(neck_dataset)).attrs)
    f = attrs["features"]
    assert (f["muscles"], f["dofs"], f["voluntary"], f["steps"]) == (72, 21, 9 + 42 + 72, 80)
    assert attrs["teacher_tone"] == HEAD_FLOOR and attrs["noise"] == 0.005 and "session" in attrs["trial_definition"]
    assert a["factor"].shape == (3, 40, 21, 73) and a["task"].shape == (3, 40, 3, 21)
    for target in a["target"]:
        yaw, pitch = gaze_angles(body, target)
        assert abs(yaw) <= 40 and abs(pitch) <= 20 and abs(np.linalg.norm(target) - 1) < 1e-6
    # Trials 0 and 2 open a chunk (chunk 2) from the upright head; trial 1 goes on from trial 0.
    up = upright_forward(body)
    np.testing.assert_allclose(a["start"][[0, 2]], [up, up], atol=1e-6)
    assert np.degrees(np.arccos(a["start"][1] @ up)) > 1.0
    m = body.model
    neck = body.group("neck")
    site, qadr = neck.end_effector_site, m.jnt_qposadr[neck.joints]
    d = mujoco.MjData(m)
    d.qpos[:] = body.seated_qpos
    jr = np.zeros((3, m.nv))
    for i, k in ((1, 0), (2, 0), (0, 79), (1, 60)):
        v = a["voluntary"][i, k].astype(np.float64)
        d.qpos[qadr], d.qvel[:] = v[9:30], 0.0
        d.qvel[m.jnt_dofadr[neck.joints]] = v[30:51]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        head = d.site_xmat[site].reshape(3, 3)
        mujoco.mj_jacSite(m, d, None, jr, site)
        if k == 0:                           # a turn starts from where the head is: no error
            np.testing.assert_allclose(v[:3], 0, atol=1e-6)
            np.testing.assert_allclose(head @ FORWARD_LOCAL, a["start"][i], atol=1e-5)
        else:                                # the hold (after 0.1 s): the plan is the upright gaze, at rest
            goal = look_rotation(a["target"][i], forward_local=FORWARD_LOCAL, up_local=UP_LOCAL)
            np.testing.assert_allclose(v[:3], rotation_error(head, goal), atol=2e-5)
            np.testing.assert_allclose(v[3:6], -jr @ d.qvel, atol=2e-5)
            np.testing.assert_allclose(v[6:9], 0, atol=1e-9)
            assert np.linalg.norm(v[:3]) > 1e-3      # a 0.1 s turn has not arrived
    w, rest = attrs["teacher_effort_weight"], attrs["teacher_tone"]
    labels = a["desired"][:, ::2].astype(np.float64)
    g = _objective_gradient(a["factor"], a["limits"], labels, w, rest)
    g = np.where(((labels <= 1e-6) & (g > 0)) | ((labels >= 1 - 1e-6) & (g < 0)), 0.0, g)
    scale = np.linalg.norm(_objective_gradient(a["factor"], a["limits"], np.full_like(labels, rest), w, rest), axis=-1)
    assert np.median(np.linalg.norm(g, axis=-1) / scale) < 1e-5
    part = tmp_path / "part"
    synthesize_motor(part, 2, NECK, progress=False, body=body)
    synthesize_motor(part, 3, NECK, progress=False, body=body)
    b = _arrays(part)
    for k in LAYOUT.arrays:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_controller_with_teacher_retraces_teacher(body):
    m, d = body.model, body.data
    rng = np.random.default_rng(11)
    target = start_random_reach(body, "left_arm", rng)
    state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    features = MotorFeatures.of(body, "left_arm")
    teacher = motor_teacher(body, "left_arm")
    path = MinimumJerk(d.site_xpos[features.site].copy(), target, 0.1)
    ref = []
    for k in range(60):
        teacher.step(d, *path.at(k * m.opt.timestep))
        ref.append(d.qpos.copy())
    mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    ctl = MotorController(m, features, TeacherPolicy(motor_teacher(body, "left_arm")), 0.1)
    ctl.reset(d, target)
    got = []
    for _ in range(60):
        ctl.step(d)
        got.append(d.qpos.copy())
    # To MuJoCo's constraint-solver tolerance (1e-8): the policy's act + (a - act) differs from the
    # teacher's a by rounding (1e-13 in the controls), which can change the solver's iteration
    # count and so move a state by up to its tolerance (6.6e-9 at step 16 here with mujoco 4.2).
    np.testing.assert_allclose(np.array(got), np.array(ref), atol=10 * m.opt.tolerance)
    assert np.abs(np.array(ref)[-1] - np.array(ref)[0]).max() > 1e-3      # it did move


def test_warm_started_teacher_meets_the_cold_teachers_optimum(body):
    """Synthesis warm-starts the static optimisations. Along a reach the warm solver produces the
    cold solver's torques (its residual, to 1e-6 of the torque); the activations agree only up to
    the problem's nearly flat directions (redundant muscles whose effort weight, 1e-4, is below
    the solvers' tolerances), which is part of the labels' step-to-step jitter (docs/motor_networks.md)."""
    m, d = body.model, body.data
    target = start_random_reach(body, "left_arm", np.random.default_rng(5))
    features = MotorFeatures.of(body, "left_arm")
    warm, cold = motor_teacher(body, "left_arm", warm_start=True), motor_teacher(body, "left_arm")
    assert warm.rest_activation == MOTOR_TONE > 0          # the co-contraction the labels are made with
    path = MinimumJerk(d.site_xpos[features.site].copy(), target, 0.1)
    worst = 0.0
    for k in range(40):
        mujoco.mj_step1(m, d)
        ref = path.at(k * m.opt.timestep)
        a, b = warm.command(d, *ref), cold.command(d, *ref)
        worst = max(worst, np.linalg.norm(a.solution.residual - b.solution.residual) / np.linalg.norm(b.solution.torque))
        d.ctrl[features.actuators] = a.ctrl
        mujoco.mj_step2(m, d)
    assert worst < 1e-6, worst
    # DesiredPolicy hands the controller exactly those labels.
    ctl = MotorController(m, features, DesiredPolicy(cold), 0.1)
    ctl.reset(d, target)
    mujoco.mj_step1(m, d)
    want = cold.command(d, *ctl.plan(0.0), desired=True).desired
    np.testing.assert_allclose(DesiredPolicy(cold)(ctl, d, ctl.plan(0.0)), want - d.act[features.actadr], atol=1e-12)


def test_training_loss_drops_and_reflex_learns_residual(dataset, tmp_path):
    paths = fit_motor(dataset, tmp_path / "run", epochs=6, batch=32, val_fraction=0.34, progress=False,
                      net={"hidden": [64, 64]})
    log = read_log(tmp_path / "run" / "voluntary" / "log.csv")
    assert log[-1]["train_loss"] < 0.7 * log[0]["train_loss"]
    vol, ref = load_model(paths["voluntary"]), load_model(paths["reflex"])
    assert vol.meta["eye"] == "voluntary" and ref.meta["eye"] == "reflex"
    assert ref.meta["config"]["base_model"] == str(paths["voluntary"].resolve())
    # The reflex's labels are the teacher's Δa minus the voluntary DNN's, over the hold only.
    plain, residual = MotorData(dataset, "reflex"), MotorData(dataset, "reflex", base_model=vol)
    (x, y), (_, r) = plain.read_chunk(0), residual.read_chunk(0)
    assert x.shape == (30, 126) and y.shape == r.shape == (30, 63)
    import torch

    g = zarr.open_group(str(dataset))
    v = g["voluntary"][0, 50:]
    np.testing.assert_array_equal(y, g["desired"][0, 50:])      # the desired activations of the hold
    np.testing.assert_allclose(y - r, vol(torch.from_numpy(v[:, :-63].copy())).detach().numpy(), atol=1e-6)
    with pytest.raises(BiolabError, match="base model only applies"):
        MotorData(dataset, "voluntary", base_model=vol)


def test_imitation_beats_zero_activation(body, dataset, tmp_path):
    """A voluntary DNN fitted to the teacher's first trial, replayed on that trial's start and target,
    stays nearer the teacher's end point than a limb whose activations go to zero."""
    m, d = body.model, body.data
    path = fit(dataset, tmp_path / "v", eye="voluntary", net={"hidden": [128, 128]}, epochs=60, batch=40,
               val_fraction=0.34, patience=60, lr=3e-3, progress=False)
    model = load_model(path)
    features = MotorFeatures.of(body, "left_arm")
    steps = 80

    def replay(policy):
        target = start_random_reach(body, "left_arm", np.random.default_rng([CFG.seed, 0]))   # trial 0's draw
        ctl = MotorController(m, features, policy, CFG.duration)
        ctl.reset(d, target)
        for _ in range(steps):
            ctl.step(d)
        return target, d.site_xpos[features.site].copy()

    class Zero:
        def reset(self):
            pass

        def __call__(self, controller, data, reference):
            return -data.act[controller.features.actadr]

    target, net_end = replay(NetworkPolicy(model))
    _, zero_end = replay(Zero())
    _, teacher_end = replay(TeacherPolicy(motor_teacher(body, "left_arm")))
    net_err, zero_err = np.linalg.norm(net_end - teacher_end), np.linalg.norm(zero_end - teacher_end)
    assert zero_err > 0.01                       # gravity alone takes the limb elsewhere
    assert net_err < 0.5 * zero_err, (net_err, zero_err)


def test_dagger_chunks_are_driven_by_the_network_and_labelled_by_the_teacher(body, dataset, tmp_path, capsys):
    import shutil

    from biolab.control import NetworkPolicy
    from biolab.data.motor import make_chunk

    paths = fit_motor(dataset, tmp_path / "run", epochs=1, batch=64, val_fraction=0.34, progress=False,
                      net={"hidden": [16]}, reflex=False)
    data = tmp_path / "data"
    shutil.copytree(dataset, data)
    cfg = MotorSynthConfig(**{**CFG.to_dict(), "executor": str(paths["voluntary"])})
    synthesize_motor(data, 4, cfg, progress=False, body=body)
    synthesize_motor(data, 4, cfg, progress=False, body=body)          # done: nothing changes
    got = _arrays(data)
    attrs = dict(zarr.open_group(str(data), mode="r").attrs)
    assert got["executor"].tolist() == [-1, -1, -1, 0] and attrs["n"] == 4
    assert attrs["executors"] == [{"model": str(paths["voluntary"].resolve()),
                                   "sha256": attrs["executors"][0]["sha256"]}] and len(attrs["executors"][0]["sha256"]) == 64
    np.testing.assert_array_equal(got["desired"][:3], _arrays(dataset)["desired"])     # the teacher's chunks untouched
    # Chunk 3 is a function of its seed and its executor: remade directly, the same bytes; driven
    # by the teacher instead, another trajectory from the same start (labels still the teacher's).
    again = make_chunk(CFG, body, 3, executor=NetworkPolicy(load_model(paths["voluntary"])), executor_index=0)
    teacher = make_chunk(CFG, body, 3)
    np.testing.assert_array_equal(again["voluntary"][0], got["voluntary"][3])
    np.testing.assert_array_equal(teacher["start"][0], got["start"][3])
    assert np.abs(teacher["voluntary"][0, -1] - got["voluntary"][3, -1]).max() > 1e-3
    # One-line refusals: a reflex model, a model of another limb, no file.
    for bad, message in ((paths["voluntary"].parent.parent / "reflex" / "model.pt", "not a model file"),
                         (tmp_path / "nothing.pt", "not a model file")):
        assert main(["synth", "motor", "--complex", "left_arm", "--n", "1", "-o", str(tmp_path / "new"),
                     "--executor", str(bad)]) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "new").exists()                            # refused before anything is made
    with pytest.raises(BiolabError, match="not a right_arm voluntary or coordination motor DNN"):
        synthesize_motor(tmp_path / "other", 1, MotorSynthConfig(complex="right_arm", executor=str(paths["voluntary"])),
                         progress=False, body=body)


def test_a_coordination_dnn_drives_dagger_chunks_and_the_teacher_poses_their_problems(body, dataset, tmp_path):
    import shutil

    from biolab.control import CoordinationPolicy
    from biolab.data.motor import make_chunk

    path = fit_motor(dataset, tmp_path / "run", voluntary=False, coordination=True, epochs=1, batch=64,
                     val_fraction=0.34, progress=False, net={"hidden": [16]})["coordination"]
    data = tmp_path / "data"
    shutil.copytree(dataset, data)
    synthesize_motor(data, 4, MotorSynthConfig(**{**CFG.to_dict(), "executor": str(path)}), progress=False, body=body)
    got = _arrays(data)
    assert got["executor"].tolist() == [-1, -1, -1, 0]
    # The network drove trial 3: remade with the same policy, the same bytes; the teacher's own
    # rollout from the same start ends elsewhere, and the problems recorded on the way differ.
    again = make_chunk(CFG, body, 3, executor=CoordinationPolicy(load_model(path), motor_teacher(body, "left_arm")),
                       executor_index=0)
    teacher = make_chunk(CFG, body, 3)
    for name in ("voluntary", "factor", "desired"):
        np.testing.assert_array_equal(again[name][0], got[name][3])
    np.testing.assert_array_equal(teacher["start"][0], got["start"][3])
    assert np.abs(teacher["voluntary"][0, -1] - got["voluntary"][3, -1]).max() > 1e-3
    assert np.abs(teacher["factor"][0, -1] - got["factor"][3, -1]).max() > 1e-3


def test_eval_cli_runs_network_and_teacher(dataset, tmp_path, capsys):
    fit_motor(dataset, tmp_path / "run", epochs=1, batch=64, val_fraction=0.34, progress=False, net={"hidden": [16]},
              coordination=True)
    assert main(["eval", "motor", str(tmp_path / "run"), "--n", "1", "-o", str(tmp_path / "ev")]) == 0
    out = capsys.readouterr().out
    assert "| final error, median |" in out and "voluntary + reflex DNNs" in out and "teacher" in out
    assert "coordination DNN" in out
    import json

    res = json.loads((tmp_path / "ev" / "motor_eval.json").read_text())
    # with a reflex, the voluntary DNN also runs alone on the same trials
    assert res["policies"] == ["network", "voluntary", "coordination", "teacher", "labels"]
    assert "its voluntary DNN alone" in out and res["push_n"] == 0 and "after_push_median_m" not in res["network"]
    assert all(res[k]["trials"] == 1 for k in res["policies"])
    assert "the labels executed" in out
    assert res["teacher"]["relative_residual_median"] is not None and res["network"]["relative_residual_median"] is None
    assert main(["eval", "motor", str(tmp_path / "run" / "reflex" / "model.pt"), "--n", "1"]) == 2
    # The coordination DNN alone is a controller of its own; two of a kind are refused.
    coordination = str(tmp_path / "run" / "coordination" / "model.pt")
    assert main(["eval", "motor", coordination, "--n", "1", "--no-teacher", "--coordination-omega", "14",
                 "-o", str(tmp_path / "ev1")]) == 0
    alone = json.loads((tmp_path / "ev1" / "motor_eval.json").read_text())
    assert alone["policies"] == ["coordination"] and alone["coordination_omega"] == 14.0 and res["coordination_omega"] == 20.0
    assert "coordination DNN (task law ω 14/s; teacher's torque computed)" in capsys.readouterr().out
    assert main(["eval", "motor", coordination, coordination, "--n", "1"]) == 2
    assert "two coordination models" in capsys.readouterr().err
    assert main(["eval", "motor", str(tmp_path / "run"), "--complex", "right_leg", "--n", "1"]) == 2
    # A push in the hold: the same targets, the limb knocked off, the largest error from the pulse on reported.
    assert main(["eval", "motor", str(tmp_path / "run"), "--n", "1", "--no-teacher", "--push", "60",
                 "-o", str(tmp_path / "ev2")]) == 0
    assert "a 60 N pulse 0.05 s after the plan's end" in capsys.readouterr().out
    pushed = json.loads((tmp_path / "ev2" / "motor_eval.json").read_text())
    assert pushed["trials"]["target"] == res["trials"]["target"] and pushed["push_n"] == 60
    for k in ("network", "voluntary"):
        assert pushed["trials"][k]["final_error"] != res["trials"][k]["final_error"]
        assert pushed[k]["after_push_median_m"] >= pushed[k]["final_error_median_m"]


def test_a_start_without_clear_posture_is_drawn_again(body, monkeypatch):
    """Synthesis and evaluation draw reaches with draw_reach, which draws again (a leg's posture
    draws often put the foot in the floor; evaluation used to stop there)."""
    from biolab.control import draw_reach, evaluate

    calls = []
    real = evaluate.start_random_reach

    def flaky(body, group, rng, tone=None):
        calls.append(rng.uniform())          # consumes the stream like a failed draw
        if len(calls) == 1:
            raise BiolabError("no posture clear of contacts in 100 draws")
        return real(body, group, rng, tone)

    monkeypatch.setattr(evaluate, "start_random_reach", flaky)
    target = draw_reach(body, "left_arm", np.random.default_rng(5), None)
    assert len(calls) == 2 and target.shape == (3,)


def test_solution_for_the_teachers_activations_is_the_teachers_own(body):
    """``Demand.solution_for`` completes any activations with the best constraint and limit forces:
    for the teacher's own activations it gives back the teacher's residual (the arm, with
    myo_sim's equality constraints, and the neck, with none)."""
    from biolab.control import HeadController, gaze_direction

    m, d = body.model, body.data
    target = start_random_reach(body, "left_arm", np.random.default_rng(2))
    teacher = motor_teacher(body, "left_arm")
    path = MinimumJerk(d.site_xpos[body.group("left_arm").end_effector_site].copy(), target, 0.3)
    for k in range(30):
        teacher.step(d, *path.at(k * m.opt.timestep))
    mujoco.mj_step1(m, d)
    cmd = teacher.command(d, *path.at(0.06))
    assert cmd.demand.constraints.shape[0] > 0
    got = cmd.demand.solution_for(cmd.solution.activation)
    np.testing.assert_allclose(got.residual, cmd.solution.residual, atol=1e-6 * np.linalg.norm(cmd.solution.torque))
    body.reset()
    head = HeadController(body)
    for _ in range(40):
        cmd = head.step(d, gaze_direction(body, 25.0, 10.0))
    assert cmd.demand.constraints.shape[0] == 0 and cmd.solution.relative_residual < 0.5
    np.testing.assert_allclose(cmd.demand.solution_for(cmd.solution.activation).residual, cmd.solution.residual,
                               atol=1e-9)


def test_a_neck_coordination_dnn_turns_the_head_and_is_evaluated_beside_the_teacher(body, neck_dataset, tmp_path,
                                                                                   capsys):
    import json

    import torch

    from biolab.control import HeadController, gaze_direction

    run = tmp_path / "run"
    fit_motor(neck_dataset, run, voluntary=False, coordination=True, epochs=1, val_fraction=0.34,
              net={"hidden": [16]}, progress=False)
    model = load_model(run / "coordination" / "model.pt")
    m, d = body.model, body.data
    body.reset()
    head = HeadController(body, coordination=model, coordination_omega=15.0)
    assert head.policy.omega == 15.0 and head.policy.teacher is head.teacher
    gaze = gaze_direction(body, -20.0, 5.0)
    for _ in range(5):
        mujoco.mj_step1(m, d)
        act = d.act[head.features.actadr].copy()
        cmd = head.control(d, gaze)
        dem = head.teacher.demand(d, *head.reference(d.time - head.start_time), omega=15.0)
        with torch.no_grad():
            x = torch.from_numpy(head.features.coordination(d, dem.torque).astype(np.float32))[None]
            wanted = model(x)[0].double().numpy()
        # The network's activations, reached as fast as activation dynamics allow, and its residual.
        np.testing.assert_allclose(cmd.demand.torque, dem.torque, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cmd.desired, wanted, atol=1e-6)
        np.testing.assert_allclose(cmd.solution.activation, np.clip(wanted, np.maximum(dem.lower, 0), dem.upper),
                                   atol=1e-6)
        np.testing.assert_allclose(cmd.solution.residual, dem.effect.T @ cmd.solution.activation - dem.torque,
                                   atol=1e-9)
        assert np.any(cmd.solution.activation != act)
        mujoco.mj_step2(m, d)
    with pytest.raises(BiolabError, match="must be a neck coordination DNN, not a left_arm coordination"):
        HeadController(body, coordination=load_model(_arm_coordination(body, tmp_path)))
    assert main(["eval", "motor", str(run), "--n", "2", "--hold", "0.2", "--coordination-omega", "12",
                 "-o", str(tmp_path / "ev")]) == 0
    out = capsys.readouterr().out
    assert "neck: 2 unseen gaze directions (seed 0)" in out and "| within 2° |" in out
    res = json.loads((tmp_path / "ev" / "motor_eval.json").read_text())
    assert res["policies"] == ["coordination", "teacher"] and res["coordination_omega"] == 12.0
    # Both on the same gaze directions, those of `biolab body head-turn --seed 0` (the teacher's).
    from biolab.control import head_turn_trials

    teacher = head_turn_trials(body, n=2, seed=0, hold_s=0.2)
    np.testing.assert_allclose(res["trials"]["teacher"]["error_turn_deg"], teacher.error_turn, atol=1e-9)
    assert res["trials"]["yaw_deg"] == teacher.yaw
    assert main(["eval", "motor", str(run), "--complex", "left_arm", "--n", "1"]) == 2
    assert "turn the head" in capsys.readouterr().err
    # DAgger on the neck: the redone last chunk is driven by the network, at the neck's task law.
    import shutil

    dagger = tmp_path / "dagger"
    shutil.copytree(neck_dataset, dagger)
    executor = str(run / "coordination" / "model.pt")
    synthesize_motor(dagger, 4, MotorSynthConfig(**{**NECK.to_dict(), "executor": executor}), progress=False, body=body)
    a, b = _arrays(neck_dataset), _arrays(dagger)
    assert b["executor"].tolist() == [-1, -1, 0, 0]
    assert zarr.open_group(str(dagger)).attrs["executors"][0]["task_omega"] == 40.0
    np.testing.assert_array_equal(a["target"][2], b["target"][2])            # the same turn, another path
    assert np.abs(a["voluntary"][2, -1, 9:30] - b["voluntary"][2, -1, 9:30]).max() > 1e-4
    np.testing.assert_array_equal(a["voluntary"][:2], b["voluntary"][:2])


def test_a_neck_voluntary_dnn_with_its_reflex_turns_the_head_without_the_teacher(body, neck_dataset, tmp_path,
                                                                                 capsys):
    """The neck's voluntary DNN in place of the whole teacher: its activations (plus the reflex's
    adjustment once the turn has ended, from the lengths latched then) reached as fast as
    activation dynamics allow, no demand computed; evaluated beside the teacher by the CLI."""
    import json

    import torch

    from biolab.control import HeadController, activation_bounds, gaze_direction

    run = tmp_path / "run"
    fit_motor(neck_dataset, run, epochs=1, val_fraction=0.34, net={"hidden": [16]}, progress=False)
    voluntary, reflex = (load_model(run / k / "model.pt") for k in ("voluntary", "reflex"))
    m, d = body.model, body.data
    body.reset()
    head = HeadController(body, voluntary=voluntary, reflex=reflex, turn=0.05)
    f = head.features
    gaze = gaze_direction(body, 15.0, -5.0)
    latched = None
    for k in range(40):
        mujoco.mj_step1(m, d)
        act = d.act[f.actadr].copy()
        if k == 0:
            head.aim(d, gaze)
        t = d.time - head.start_time
        if latched is None and t >= 0.05 - 1e-9:
            latched = f.lengths(d)
        x = torch.from_numpy(f.voluntary(d, head.reference(t))[:f.voluntary_inputs].astype(np.float32))[None]
        r = torch.from_numpy(f.reflex(d, latched).astype(np.float32))[None]
        lower, upper = activation_bounds(m, d, head.actuators)
        cmd = head.control(d, gaze)
        with torch.no_grad():
            wanted = voluntary(x)[0].double().numpy() + (0 if latched is None else reflex(r)[0].double().numpy())
        np.testing.assert_allclose(cmd.desired, wanted, atol=1e-6)
        np.testing.assert_allclose(cmd.solution.activation, np.clip(wanted, np.maximum(lower, 0), np.minimum(upper, 1)),
                                   atol=1e-6)
        assert cmd.demand is None and cmd.solution.residual is None and np.any(cmd.solution.activation != act)
        mujoco.mj_step2(m, d)
    assert latched is not None and np.array_equal(head.held, latched)
    with pytest.raises(BiolabError, match="not both"):
        HeadController(body, voluntary=voluntary, coordination=voluntary)
    with pytest.raises(BiolabError, match="give voluntary= too"):
        HeadController(body, reflex=reflex)
    with pytest.raises(BiolabError, match="must be a neck voluntary DNN, not a neck reflex"):
        HeadController(body, voluntary=reflex)
    assert main(["eval", "motor", str(run), "--n", "2", "--hold", "0.2", "-o", str(tmp_path / "ev")]) == 0
    out = capsys.readouterr().out
    assert "| | voluntary + reflex DNNs (data at task law ω 10/s) | its voluntary DNN alone | teacher |" in out
    res = json.loads((tmp_path / "ev" / "motor_eval.json").read_text())
    assert res["policies"] == ["network", "voluntary", "teacher"] and res["reflex"]
    # the same turns without the reflex (its adjustment, from the turn's end on, changes where they end)
    assert res["trials"]["voluntary"]["error_final_deg"] != res["trials"]["network"]["error_final_deg"]
    assert res["network"]["relative_residual_median"] is None and res["teacher"]["relative_residual_median"] < 0.1
    # The network and the teacher turn towards the same gaze directions, the teacher as without it.
    from biolab.control import head_turn_trials

    teacher = head_turn_trials(body, n=2, seed=0, hold_s=0.2)
    np.testing.assert_allclose(res["trials"]["teacher"]["error_turn_deg"], teacher.error_turn, atol=1e-9)
    assert res["trials"]["yaw_deg"] == teacher.yaw


def _arm_coordination(body, tmp_path):
    data = synthesize_motor(tmp_path / "arm_data", 2, CFG, progress=False, body=body)
    return fit(data, tmp_path / "arm", eye="coordination", epochs=1, net={"hidden": [8]}, val_fraction=0.5,
               progress=False)
