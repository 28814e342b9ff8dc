"""rsmp_jax.nn: shapes init promises equal what apply gives; layers equal slow numpy references."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rsmp_jax.nn import init as initializers
from rsmp_jax.nn import layers
from rsmp_jax.nn.layers import conv2d, dense, max_pool, sequential
from rsmp_jax.nn.norm import batch_norm, group_norm, layer_norm
from rsmp_jax.nn.resize import interpolation_matrix, resize_bilinear
from rsmp_jax.nn.resnet import resnet18_stages
from rsmp_jax.nn.unet import resnet_unet

KEY = jax.random.key(0)


def numpy_conv(x, w, b, stride, pads, dilation):
    """Direct sum over output pixels and kernel taps; x (B,H,W,C), w (kh,kw,C,F)."""
    x = np.pad(x, ((0, 0), pads[0], pads[1], (0, 0)))
    kh, kw, _, f = w.shape
    out_h = (x.shape[1] - dilation * (kh - 1) - 1) // stride + 1
    out_w = (x.shape[2] - dilation * (kw - 1) - 1) // stride + 1
    y = np.zeros((x.shape[0], out_h, out_w, f))
    for i, j, a, c in itertools.product(range(out_h), range(out_w), range(kh), range(kw)):
        y[:, i, j] += x[:, i * stride + a * dilation, j * stride + c * dilation] @ w[a, c]
    return y + b


@pytest.mark.parametrize("channels,kernel,stride,padding,dilation", [
    (c, k, s, p, d) for c, k, s, p, d in itertools.product((1, 5), (1, 3), (1, 2), (0, 1, "SAME", "VALID"), (1, 2))
])
def test_conv2d_init_shape_equals_apply_shape(channels, kernel, stride, padding, dilation):
    layer = conv2d(4, kernel, stride, padding, dilation)
    out_shape, params = layer.init(KEY, (9, 8, channels))
    y = layer.apply(params, jnp.zeros((2, 9, 8, channels)))
    assert y.shape == (2, *out_shape)
    assert params["w"].shape == (kernel, kernel, channels, 4)


@pytest.mark.parametrize("stride,padding,dilation", [(1, 1, 1), (2, 3, 1), (1, 2, 2), (2, ((1, 0), (2, 1)), 1)])
def test_conv2d_equals_numpy_reference(stride, padding, dilation):
    layer = conv2d(3, 3, stride, padding, dilation, b_init=initializers.normal(1.0))
    _, params = layer.init(KEY, (7, 6, 2))
    x = np.random.default_rng(1).normal(size=(2, 7, 6, 2)).astype(np.float32)
    pads = ((padding, padding), (padding, padding)) if isinstance(padding, int) else padding
    want = numpy_conv(x, np.asarray(params["w"]), np.asarray(params["b"]), stride, pads, dilation)
    np.testing.assert_allclose(layer.apply(params, jnp.asarray(x)), want, rtol=1e-5, atol=1e-5)


def assert_equals_numpy_and_xla_gradients(layer, in_hw, channels, stride, padding, dilation, seed):
    """layer.apply equals the numpy sum, and its gradients XLA's convolution's."""
    _, params = layer.init(KEY, (*in_hw, channels))
    x = np.random.default_rng(seed).normal(size=(2, *in_hw, channels)).astype(np.float32)
    pads = ((padding, padding), (padding, padding))
    want = numpy_conv(x, np.asarray(params["w"]), np.asarray(params["b"]), stride, pads, dilation)
    np.testing.assert_allclose(layer.apply(params, jnp.asarray(x)), want, rtol=1e-5, atol=1e-5)
    xla = lambda p, x: jax.lax.conv_general_dilated(x, p["w"], (stride, stride), pads, rhs_dilation=(dilation, dilation),
                                                    dimension_numbers=("NHWC", "HWIO", "NHWC")) + p["b"]
    g = jnp.asarray(np.random.default_rng(seed + 1).normal(size=want.shape), jnp.float32)
    got = jax.vjp(layer.apply, params, jnp.asarray(x))[1](g)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(jax.vjp(xla, params, jnp.asarray(x))[1](g))):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("in_hw,stride,padding,dilation", [((2, 2), 1, 1, 1), ((4, 3), 2, 1, 1), ((2, 2), 1, 2, 2)])
def test_conv2d_small_output_matmul_path_equals_reference_with_gradients(in_hw, stride, padding, dilation):
    """Outputs of <= IM2COL_MAX_PIXELS pixels take the im2col matmul path."""
    layer = conv2d(4, 3, stride, padding, dilation, b_init=initializers.normal(1.0))
    out_shape, _ = layer.init(KEY, (*in_hw, 3))
    assert out_shape[0] * out_shape[1] <= layers.IM2COL_MAX_PIXELS
    assert_equals_numpy_and_xla_gradients(layer, in_hw, 3, stride, padding, dilation, seed=8)


@pytest.mark.parametrize("in_hw,stride", [((6, 5), 1), ((7, 6), 2), ((8, 8), 2)])
def test_conv2d_pointwise_matmul_path_equals_reference_with_gradients(in_hw, stride):
    """Unpadded 1 x 1 kernels (the UNet's laterals, head and downsampling shortcuts) take the
    matmul path, also where the output has more than IM2COL_MAX_PIXELS pixels."""
    layer = conv2d(4, 1, stride, 0, b_init=initializers.normal(1.0))
    assert_equals_numpy_and_xla_gradients(layer, in_hw, 3, stride, 0, 1, seed=10)


@pytest.mark.parametrize("window,stride,padding", [(2, None, 0), (3, 2, 1), (3, 1, 0), (2, 2, "SAME")])
def test_max_pool_shape_and_numpy_reference(window, stride, padding):
    layer = max_pool(window, stride, padding)
    x = np.random.default_rng(2).normal(size=(2, 7, 8, 3)).astype(np.float32)
    out_shape, params = layer.init(KEY, x.shape[1:])
    y = np.asarray(layer.apply(params, jnp.asarray(x)))
    assert y.shape == (2, *out_shape)
    s = stride or window
    pad_top = padding if isinstance(padding, int) else (y.shape[1] - 1) * s + window - 7 >> 1
    pad_left = padding if isinstance(padding, int) else (y.shape[2] - 1) * s + window - 8 >> 1
    for i, j in itertools.product(range(y.shape[1]), range(y.shape[2])):
        r0, c0 = i * s - pad_top, j * s - pad_left
        patch = x[:, max(r0, 0):r0 + window, max(c0, 0):c0 + window]
        np.testing.assert_allclose(y[:, i, j], patch.max((1, 2)))


@pytest.mark.parametrize("shape", [(7, 5), (2, 3, 4, 5)])
def test_matmul_last_equals_einsum_with_gradients(shape):
    """The flattened 2-D product (conv2d's matmul paths, dense) against the N-D contraction."""
    rng = np.random.default_rng(12)
    x, w = (jnp.asarray(rng.normal(size=s), jnp.float32) for s in (shape, (5, 6)))
    einsum = lambda x, w: jnp.einsum("...k,kn->...n", x, w)
    np.testing.assert_allclose(layers.matmul_last(x, w), np.einsum("...k,kn->...n", x, w), rtol=1e-5, atol=1e-5)
    g = jnp.asarray(rng.normal(size=(*shape[:-1], 6)), jnp.float32)
    for a, b in zip(jax.vjp(layers.matmul_last, x, w)[1](g), jax.vjp(einsum, x, w)[1](g)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)


def test_dense_shape_and_value():
    layer = dense(5)
    out_shape, params = layer.init(KEY, (3,))
    x = jnp.arange(6.0).reshape(2, 3)
    assert out_shape == (5,)
    np.testing.assert_allclose(layer.apply(params, x), np.asarray(x) @ np.asarray(params["w"]), rtol=1e-6)


def numpy_resize_align_corners(x, out_h, out_w):
    """Per output pixel: sample input at i (n_in - 1) / (n_out - 1), bilinear from 4 neighbours."""
    _, h, w, _ = x.shape
    y = np.zeros((x.shape[0], out_h, out_w, x.shape[3]))
    for i, j in itertools.product(range(out_h), range(out_w)):
        u = i * (h - 1) / (out_h - 1) if out_h > 1 else 0.0
        v = j * (w - 1) / (out_w - 1) if out_w > 1 else 0.0
        r, c = min(int(u), h - 1), min(int(v), w - 1)
        r1, c1 = min(r + 1, h - 1), min(c + 1, w - 1)
        fu, fv = u - r, v - c
        y[:, i, j] = ((1 - fu) * (1 - fv) * x[:, r, c] + (1 - fu) * fv * x[:, r, c1]
                      + fu * (1 - fv) * x[:, r1, c] + fu * fv * x[:, r1, c1])
    return y


@pytest.mark.parametrize("in_hw,out_hw", [((4, 5), (8, 10)), ((3, 3), (7, 4)), ((6, 4), (3, 2)), ((1, 2), (2, 1))])
def test_resize_bilinear_equals_reference(in_hw, out_hw):
    x = np.random.default_rng(3).normal(size=(2, *in_hw, 3)).astype(np.float32)
    y = np.asarray(resize_bilinear(jnp.asarray(x), out_hw))
    np.testing.assert_allclose(y, numpy_resize_align_corners(x, *out_hw), rtol=1e-5, atol=1e-6)
    if min(out_hw) > 1:  # align_corners: the four corners are copied exactly
        np.testing.assert_allclose(y[:, [0, 0, -1, -1], [0, -1, 0, -1]], x[:, [0, 0, -1, -1], [0, -1, 0, -1]],
                                   rtol=1e-6)


def test_resize_bilinear_gradient_equals_one_einsum():
    """The rows-then-columns products (separable_matmul) against the obvious three-operand einsum."""
    x = jnp.asarray(np.random.default_rng(4).normal(size=(2, 4, 5, 3)), jnp.float32)
    g = jnp.asarray(np.random.default_rng(5).normal(size=(2, 8, 10, 3)), jnp.float32)
    rows, cols = interpolation_matrix(8, 4), interpolation_matrix(10, 5)
    reference = lambda x: jnp.einsum("Hh,Ww,bhwc->bHWc", rows, cols, x)
    got, want = (jax.vjp(f, x)[1](g)[0] for f in (lambda x: resize_bilinear(x, (8, 10)), reference))
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_interpolation_matrix_rows_sum_to_one():
    np.testing.assert_allclose(interpolation_matrix(9, 4).sum(1), 1.0, rtol=1e-6)


def test_batch_norm_train_and_eval():
    layer = batch_norm(momentum=0.1)
    out_shape, params, stats = layer.init(KEY, (3, 4, 2))
    assert out_shape == (3, 4, 2)
    x = np.random.default_rng(4).normal(2.0, 3.0, size=(5, 3, 4, 2)).astype(np.float32)
    y, new_stats = layer.apply(params, stats, jnp.asarray(x), train=True)
    flat = x.reshape(-1, 2)
    np.testing.assert_allclose(y, (x - flat.mean(0)) / np.sqrt(flat.var(0) + 1e-5), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(new_stats["mean"], 0.1 * flat.mean(0), rtol=1e-5)
    np.testing.assert_allclose(new_stats["var"], 0.9 + 0.1 * flat.var(0, ddof=1), rtol=1e-5)
    y_eval, same = layer.apply(params, new_stats, jnp.asarray(x), train=False)
    assert same is new_stats
    want = (x - np.asarray(new_stats["mean"])) / np.sqrt(np.asarray(new_stats["var"]) + 1e-5)
    np.testing.assert_allclose(y_eval, want, rtol=1e-4, atol=1e-4)


def two_pass_batch_norm(params, x, eps=1e-5):
    """The obvious batch norm in training mode: mean, then the variance around it."""
    mean = jnp.mean(x, (0, 1, 2))
    var = jnp.mean(jnp.square(x - mean), (0, 1, 2))
    return (x - mean) / jnp.sqrt(var + eps) * params["scale"] + params["bias"]


@pytest.mark.parametrize("loc,running_mean", [(2.0, 0.0), (50.0, 49.0)])
def test_batch_norm_one_pass_equals_two_pass_with_gradients(loc, running_mean):
    layer = batch_norm()
    _, params, stats = layer.init(KEY, (6, 5, 3))
    stats = {**stats, "mean": jnp.full((3,), running_mean)}
    params = {"scale": jnp.asarray([0.5, 1.0, 2.0]), "bias": jnp.asarray([0.1, -0.2, 0.3])}
    x = jnp.asarray(np.random.default_rng(6).normal(loc, 3.0, size=(4, 6, 5, 3)), jnp.float32)
    g = jnp.asarray(np.random.default_rng(7).normal(size=x.shape), jnp.float32)
    fast = jax.vjp(lambda p, x: layer.apply(p, stats, x, train=True)[0], params, x)
    slow = jax.vjp(two_pass_batch_norm, params, x)
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-4, atol=1e-4)
    for got, want in zip(jax.tree.leaves(fast[1](g)), jax.tree.leaves(slow[1](g))):
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    y, _ = layer.apply(params, stats, x.astype(jnp.bfloat16), train=True)
    assert y.dtype == jnp.bfloat16


def test_layer_and_group_norm_equal_numpy():
    x = np.random.default_rng(5).normal(1.0, 2.0, size=(2, 3, 4, 6)).astype(np.float32)
    _, ln = layer_norm().init(KEY, x.shape[1:])
    want = (x - x.mean(-1, keepdims=True)) / np.sqrt(x.var(-1, keepdims=True) + 1e-5)
    np.testing.assert_allclose(layer_norm().apply(ln, jnp.asarray(x)), want, rtol=1e-4, atol=1e-4)
    gn_layer = group_norm(3)
    _, gn = gn_layer.init(KEY, x.shape[1:])
    g = x.reshape(2, 3, 4, 3, 2)
    want = ((g - g.mean((1, 2, 4), keepdims=True)) / np.sqrt(g.var((1, 2, 4), keepdims=True) + 1e-5)).reshape(x.shape)
    np.testing.assert_allclose(gn_layer.apply(gn, jnp.asarray(x)), want, rtol=1e-4, atol=1e-4)
    with pytest.raises(ValueError):
        group_norm(4).init(KEY, x.shape[1:])


@pytest.mark.parametrize("initializer,std", [(initializers.he_normal("fan_in"), np.sqrt(2 / (3 * 3 * 16))),
                                             (initializers.he_normal("fan_out"), np.sqrt(2 / (3 * 3 * 32))),
                                             (initializers.he_uniform(0.0), np.sqrt(2 / (3 * 3 * 16))),
                                             (initializers.glorot_uniform(), np.sqrt(2 / (9 * 16 + 9 * 32)))])
def test_initialiser_spread(initializer, std):
    w = np.asarray(initializer(KEY, (3, 3, 16, 32)))
    assert abs(w.std() / std - 1) < 0.05 and abs(w.mean()) < 0.1 * std


def test_sequential_names_params_and_state():
    net = sequential([("conv", conv2d(4, 3, 1, 1)), ("bn", batch_norm())])
    out_shape, params, state = net.init(KEY, (5, 5, 2))
    assert set(params) == {"conv", "bn"} and set(state) == {"conv", "bn"} and state["conv"] == {}
    y, new_state = net.apply(params, state, jnp.ones((1, 5, 5, 2)), train=True)
    assert y.shape == (1, *out_shape)
    assert jax.tree.structure(new_state) == jax.tree.structure(state)


def abstract_init(module, in_shape):
    """module.init without computing any array: (out_shape, params, state) of ShapeDtypeStructs."""
    shapes = []

    def init(key):
        out_shape, params, state = module.init(key, in_shape)
        shapes.append(out_shape)
        return params, state

    params, state = jax.eval_shape(init, KEY)
    return shapes[0], params, state


def _count(tree):
    return sum(int(np.prod(leaf.shape)) for leaf in jax.tree.leaves(tree))


def test_resnet18_stages_strides_and_parameter_count():
    """Width 1 with a 27-channel stem: torchvision resnet18 without fc (11,176,512) with conv1
    widened from 3 to 27 input channels (+ 7*7*24*64)."""
    shape, total = (64, 64, 27), 0
    for (name, stage), stride, channels in zip(resnet18_stages(1.0), (2, 4, 8, 16, 32), (64, 64, 128, 256, 512)):
        shape, params, _ = abstract_init(stage, shape)
        assert shape == (64 // stride, 64 // stride, channels), name
        total += _count(params)
    assert total == 11_176_512 + 7 * 7 * 24 * 64


def test_resnet_unet_parameter_count_equals_l2m():
    """L2M's PyTorch ResNetUNet(27 in, 27 out) has 17,895,323 parameters as PyTorch counts them
    (conv weights and biases, batch-norm gamma and beta; running statistics are buffers): every
    decoder convrelu is Conv -> BatchNorm2d -> ReLU, 2 x 2,368 BN parameters over the decoder."""
    _, params, state = abstract_init(resnet_unet(27, 1.0), (64, 64, 27))
    assert _count(params) == 17_895_323
    assert sum(_count(block["bn"]) for name, block in params["decoder"].items() if name != "head") == 2 * 2_368
    assert set(params) == {"encoder", "decoder", "hooks"} and params["hooks"] == {}
    assert set(state["decoder"]) == set(params["decoder"]) - {"head"}


@pytest.mark.parametrize("width,hw", [(0.125, (32, 64)), (0.25, (64, 32))])
def test_resnet_unet_shapes(width, hw):
    net = resnet_unet(5, width)
    out_shape, params, state = abstract_init(net, (*hw, 27))
    logits, new_state, aux = jax.eval_shape(lambda p, s, x: net.apply(p, s, x, train=True), params, state,
                                            jax.ShapeDtypeStruct((2, *hw, 27), jnp.float32))
    assert out_shape == (*hw, 5) and logits.shape == (2, *hw, 5) and aux == {}
    assert jax.tree.structure(new_state) == jax.tree.structure(state)
    assert "lat0" in params["decoder"] and "orig0" in params["decoder"]
    with pytest.raises(ValueError):
        net.init(KEY, (48, 64, 27))
