"""The paper's vision DNNs: exact parameter counts, initialisers, activations, determinism, int8 stacks."""

import math

import pytest
import torch

from biolab import BiolabError
from biolab.nets import (ACTIVATIONS, INITIALISERS, QuantizedVisionStack, ScaledNet, VisionDNN, VisionStack, foveation_dnn,
                         limb_vision_dnn)
from biolab.nets.fronts import make_front


def test_paper_parameter_counts():
    assert foveation_dnn().num_parameters == 11_458_227
    assert limb_vision_dnn().num_parameters == 11_458_253


def test_forward_shapes_and_linear_output():
    net = VisionDNN(30, 3, hidden=(8, 4))
    assert net(torch.zeros(5, 30)).shape == (5, 3)
    assert isinstance(net.layers[-1], torch.nn.Linear)  # regression output, no activation


def test_same_seed_same_weights_other_seed_other_weights():
    a, b, c = (VisionDNN(40, 2, hidden=(16,), seed=s) for s in (1, 1, 2))
    assert torch.equal(a.layers[0].weight, b.layers[0].weight)
    assert not torch.equal(a.layers[0].weight, c.layers[0].weight)


@pytest.mark.parametrize("init, expected_std", [
    ("he_normal", math.sqrt(2 / 2000)), ("glorot_normal", math.sqrt(2 / 2500)),
    ("normal", 0.05), ("he_uniform", math.sqrt(6 / 2000) / math.sqrt(3)),
    ("lecun_uniform", math.sqrt(3 / 2000) / math.sqrt(3)), ("uniform", 0.05 / math.sqrt(3)),
    ("glorot_uniform", math.sqrt(6 / 2500) / math.sqrt(3)),
])
def test_initialiser_spread(init, expected_std):
    w = VisionDNN(2000, 2, hidden=(500,), init=init).layers[0].weight
    assert abs(w.mean().item()) < 0.05 * expected_std + 1e-4
    assert w.std().item() == pytest.approx(expected_std, rel=0.02)


def test_constant_and_orthogonal_initialisers():
    assert torch.all(VisionDNN(10, 2, hidden=(4,), init="zeros").layers[0].weight == 0)
    assert torch.all(VisionDNN(10, 2, hidden=(4,), init="ones").layers[0].weight == 1)
    w = VisionDNN(10, 2, hidden=(4,), init="orthogonal").layers[0].weight   # (4, 10): rows orthonormal
    assert torch.allclose(w @ w.T, torch.eye(4), atol=1e-5)


def test_keras_hard_sigmoid():
    hs = ACTIVATIONS["hard_sigmoid"]()
    assert hs(torch.tensor([-3.0, 0.0, 1.0, 3.0])).tolist() == pytest.approx([0.0, 0.5, 0.7, 1.0])


def test_lists_cover_the_papers_sweeps():
    assert len(ACTIVATIONS) == 7 and len(INITIALISERS) == 10


def test_bad_configuration_is_one_line():
    for kwargs in (dict(activation="gelu"), dict(init="xavier"), dict(hidden=(0,))):
        with pytest.raises(BiolabError) as e:
            VisionDNN(10, 2, **kwargs)
        assert "\n" not in str(e.value)
    with pytest.raises(BiolabError, match="in_features=7"):
        VisionDNN(10, 2, hidden=(4,))(torch.zeros(1, 7))


def _scaled_models(features, hidden, outs):
    # scaled as training scales U(0, 1) inputs (per-input means, one input scale per network)
    g = torch.Generator().manual_seed(0)
    models = []
    for i, out in enumerate(outs):
        net = VisionDNN(features, out, hidden=hidden, seed=i)
        mean = 0.5 + 0.05 * torch.randn(features, generator=g)
        scale = torch.full((features,), 0.25 + 0.1 * float(torch.rand(1, generator=g)))
        models.append(ScaledNet(net, mean, scale, torch.randn(out, generator=g),
                                1 + torch.rand(out, generator=g)).eval())
    return models


@pytest.mark.parametrize("features, hidden", [(300, (64, 32)), (37, ())])
def test_quantized_stack_matches_each_network_on_its_own_input(features, hidden):
    outs, inputs = (2, 2, 3, 3, 3), [0, 1, 0, 1, 1]
    models = _scaled_models(features, hidden, outs)
    q = QuantizedVisionStack(models, inputs)
    assert q.q0.dtype == torch.int8 and q.q0.shape[1] % 16 == 0          # the int8 kernel's blocks
    x = torch.rand(2, 256, features, generator=torch.Generator().manual_seed(1))   # not the global RNG
    got = q(x)
    for m, i, g in zip(models, inputs, got):
        with torch.no_grad():
            exact, other = m(x[i]), m(x[1 - i])
        spread = exact.std(0)
        err = (g - exact) / spread
        # rounding happens, and costs about 1% of the spread (random networks; worst of 256)
        assert 0 < float(err.pow(2).mean().sqrt()) < 0.015 and float(err.abs().max()) < 0.06
        assert ((g - other).abs() / spread).max() > 0.5                  # each reads its own input


def test_quantized_stack_runs_networks_of_other_fronts_and_input_sizes_together():
    """The cannon's mix: red-ON foveation networks beside luminance and raw-ONV ones, one product
    per (eye, front) group, each output its own network's within the int8 rounding."""
    features = 3 * 40
    models = _scaled_models(40, (16, 8), (2, 2)) + _scaled_models(40, (16, 8), (3, 3)) + _scaled_models(features, (16, 8), (3,))
    for m, front in zip(models, ("red_on", "red_on", "luminance", "luminance", "raw")):
        m.front = make_front(front)
    inputs = [0, 1, 0, 1, 1]
    q = QuantizedVisionStack(models, inputs)
    assert q.group_keys == [(0, "red_on"), (1, "red_on"), (0, "luminance"), (1, "luminance"), (1, "raw")]
    x = torch.rand(2, 256, features, generator=torch.Generator().manual_seed(2))
    for m, i, g in zip(models, inputs, q(x)):
        with torch.no_grad():
            exact = m(x[i])
            other = m(x[1 - i])
        err = (g - exact) / exact.std(0)
        # the fronts' outputs are not the U(0, 1) the scaling assumes: rounding costs 1-2% here
        assert float(err.pow(2).mean().sqrt()) < 0.03 and float(err.abs().max()) < 0.15
        assert ((g - other).abs() / exact.std(0)).max() > 0.5            # each reads its own eye
    with pytest.raises(BiolabError, match="same hidden widths"):
        QuantizedVisionStack(models[:1] + _scaled_models(40, (16,), (3,)), [0, 1])
    with pytest.raises(BiolabError, match="same input front.*mixed fronts"):
        VisionStack(models[:3])


def test_quantized_stack_refuses_bad_inputs():
    models = _scaled_models(40, (8,), (2, 3))
    with pytest.raises(BiolabError, match="one input index"):
        QuantizedVisionStack(models, [0])
    with pytest.raises(BiolabError, match="unused"):
        QuantizedVisionStack(models, [0, 2])
    q = QuantizedVisionStack(models, [0, 0])
    with pytest.raises(BiolabError, match=r"inputs shaped \(1, B, F\)"):
        q(torch.rand(2, 1, 40))


def test_red_on_front_is_the_rectified_red_opponent_of_a_channel_major_onv():
    from biolab.nets.fronts import make_front

    # three photoreceptors: a red ball, grey sky, a skin-coloured limb
    rgb = torch.tensor([[0.9, 0.05, 0.05], [0.5, 0.5, 0.5], [0.8, 0.58, 0.45]])
    onv = rgb.T.reshape(1, 9)                                      # [R1 R2 R3 G1 … B3]
    front = make_front("red_on")
    assert front.out_features(9) == 3
    assert front(onv)[0].tolist() == pytest.approx([0.85, 0.0, 0.22])
    assert torch.equal(make_front("raw")(onv), onv)
    with pytest.raises(BiolabError, match="RGB ONV"):
        front.out_features(10)
    with pytest.raises(BiolabError, match="unknown input front 'blue'"):
        make_front("blue")
    # luminance: Rec. 709 weights of each photoreceptor's linear RGB (white 1 is 1); sees the
    # green and blue arms the red-ON channel is blind to
    lum = make_front("luminance")
    arms = torch.tensor([[1.0, 1.0, 1.0], [0.15, 0.70, 0.20], [0.15, 0.35, 0.85]]).T.reshape(1, 9)
    assert lum(arms)[0].tolist() == pytest.approx([1.0, 0.2126 * 0.15 + 0.7152 * 0.70 + 0.0722 * 0.20,
                                                   0.2126 * 0.15 + 0.7152 * 0.35 + 0.0722 * 0.85])
    assert front(arms)[0, 1:].tolist() == [0.0, 0.0] and lum.out_features(9) == 3
    with pytest.raises(BiolabError, match="the luminance front needs an RGB ONV"):
        lum.out_features(10)


def test_label_knee_compresses_far_labels_and_inverts_exactly():
    from biolab.nets.scaled import compress, expand

    y = torch.tensor([-40.0, -2.0, -0.1, 0.0, 0.1, 2.0, 40.0], dtype=torch.float64)
    z = compress(y, 2.0)
    assert torch.allclose(expand(z, 2.0), y, atol=1e-12)
    assert z[4] == pytest.approx(0.1, rel=1e-3)                   # linear near the fovea
    assert z[6] == pytest.approx(2.0 * math.asinh(20.0)) and z[6] < 8  # logarithmic far out
    assert torch.equal(compress(y, 0.0), y) and torch.equal(expand(y, 0.0), y)
    with pytest.raises(BiolabError, match="knee"):
        ScaledNet(VisionDNN(3, 2, hidden=()), torch.zeros(3), torch.ones(3), torch.zeros(2), torch.ones(2), knee=-1)


def test_stacks_apply_each_models_front_and_knee():
    from biolab.nets import VisionStack

    g = torch.Generator().manual_seed(3)
    models = [ScaledNet(VisionDNN(60, out, hidden=(32,), seed=i), 0.1 * torch.rand(60, generator=g),
                        torch.full((60,), 0.2), torch.randn(out, generator=g), torch.ones(out),
                        front="red_on", knee=knee).eval()
              for i, (out, knee) in enumerate(((2, 2.0), (3, 0.0)))]
    x = torch.rand(2, 64, 180, generator=g)
    with torch.no_grad():
        exact = [m(x[i]) for i, m in enumerate(models)]
        plain = VisionStack(models)(x)
        quant = QuantizedVisionStack(models, [0, 1])(x)
    for e, p, q in zip(exact, plain, quant):
        assert torch.allclose(p, e, atol=1e-5)
        assert float(((q - e) / e.std(0)).pow(2).mean().sqrt()) < 0.02
    raw = ScaledNet(VisionDNN(60, 2, hidden=(32,)), torch.zeros(60), torch.ones(60), torch.zeros(2), torch.ones(2))
    with pytest.raises(BiolabError, match="same input front"):
        VisionStack([models[0], raw])


def test_numpy_net_computes_each_motor_model_kind_as_its_module():
    import numpy as np

    from biolab.nets.single import NumpyNet, single_sample

    g = torch.Generator().manual_seed(5)
    kinds = [dict(), dict(bounded=True), dict(knee=0.5)]
    for i, kind in enumerate(kinds):
        model = ScaledNet(VisionDNN(40, 7, hidden=(64, 32, 16), seed=i), torch.randn(40, generator=g),
                          0.5 + torch.rand(40, generator=g), torch.randn(7, generator=g),
                          0.5 + torch.rand(7, generator=g), **kind).eval()
        f = single_sample(model)
        assert isinstance(f, NumpyNet)
        for x in 3 * torch.randn(20, 40, generator=g):
            with torch.no_grad():
                want = model(x[None])[0].double().numpy()
            got = f(x.numpy())
            assert got.dtype == np.float64 and got.shape == (7,)
            assert np.allclose(got, want, rtol=1e-5, atol=1e-6), kind
    with pytest.raises(BiolabError, match="one vector of 40 values"):
        f(np.zeros(41))
    # other fronts and activations keep the module: the same values, through torch
    red = ScaledNet(VisionDNN(20, 2, hidden=(8,), activation="tanh"), torch.zeros(20), torch.ones(20),
                    torch.zeros(2), torch.ones(2), front="red_on").eval()
    assert not NumpyNet.supports(red) and not isinstance(single_sample(red), NumpyNet)
    x = torch.rand(60, generator=g)
    with torch.no_grad():
        assert np.array_equal(single_sample(red)(x.numpy()), red(x[None])[0].double().numpy())
    with pytest.raises(BiolabError, match="NumpyNet takes"):
        NumpyNet(red)
