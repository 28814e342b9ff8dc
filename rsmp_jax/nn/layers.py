"""Layers as (init, apply) pairs over named dicts, in the manner of stax.

A stateless `Layer`: `out_shape, params = layer.init(key, in_shape)`, `y = layer.apply(params, x)`.
A `Module` carries mutable statistics (batch norm's running mean and variance), explicitly:
`out_shape, params, state = module.init(key, in_shape)`,
`y, new_state = module.apply(params, state, x, train=True)`.
`lift(layer)` turns a Layer into a Module with state {}; `sequential` chains Modules by name.
A `BlockHook` runs on a block's output with the network input beside it:
`x, new_state, aux = hook.apply(params, state, x, inputs, train=...)`.

Shapes passed to `init` are per example, without the batch axis: (H, W, C) for images (NHWC
layout), (D,) for vectors. `apply` takes a batch: (B, H, W, C) or (B, D). Params are named dicts
({"w": ..., "b": ...}); a layer without parameters has params {}.
"""

from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp

from rsmp_jax.nn import init as initializers


class Layer(NamedTuple):
    init: Callable   # (key, in_shape) -> (out_shape, params)
    apply: Callable  # (params, x) -> y


class Module(NamedTuple):
    init: Callable   # (key, in_shape) -> (out_shape, params, state)
    apply: Callable  # (params, state, x, *, train: bool) -> (y, new_state)


class BlockHook(NamedTuple):
    """A layer a network runs on one block's output, with the network input beside it (the
    Relationship Reasoning Layers are such hooks, rsmp_jax.graph.reasoning)."""
    init: Callable   # (key, feature_shape, input_shape) -> (params, state)
    apply: Callable  # (params, state, x, inputs, *, train: bool) -> (x, new_state, aux)


def _pair(value) -> tuple[int, int]:
    return (value, value) if isinstance(value, int) else tuple(value)


def _padding_pairs(padding, kernel, dilation, stride, in_hw):
    """Explicit ((top, bottom), (left, right)) padding for an int, a pair, pairs, "SAME" or "VALID"."""
    if padding == "VALID":
        return ((0, 0), (0, 0))
    if padding == "SAME":
        return tuple(jax.lax.padtype_to_pads(in_hw, [d * (k - 1) + 1 for k, d in zip(kernel, dilation)],
                                             stride, "SAME"))
    if isinstance(padding, int):
        return ((padding, padding), (padding, padding))
    return tuple(_pair(p) for p in padding)


def _out_size(size, pads, kernel, stride, dilation):
    return (size + pads[0] + pads[1] - dilation * (kernel - 1) - 1) // stride + 1


# Outputs of at most this many pixels per map go through _im2col_conv: XLA's CPU convolution is
# pathologically slow there (ResNet-18's layer4 at 2 x 2: 300 ms fwd+bwd against ~1 ms as a matmul,
# benchmarks/bench_layers.py).
IM2COL_MAX_PIXELS = 4


def matmul_last(x, w):
    """x (..., K) @ w (K, N) -> (..., N) as one 2-D matrix product over the flattened leading axes
    (the same sums): XLA's CPU backend runs the N-D form's kernel gradient, a contraction over
    several axes, 1.1-2.1x slower fwd + bwd (`benchmarks/bench_alternatives.py --parts flat`)."""
    return (x.reshape(-1, x.shape[-1]) @ w).reshape(*x.shape[:-1], w.shape[-1])


def _im2col_conv(x, w, strides, pads, dilations, out_hw):
    """The same convolution as one matrix product: (B oh ow, kh kw C) patches @ (kh kw C, F)."""
    kh, kw, c, f = w.shape
    x = jnp.pad(x, ((0, 0), *pads, (0, 0)))
    taps = [jax.lax.slice(x, (0, i * dilations[0], j * dilations[1], 0),
                          (x.shape[0], i * dilations[0] + (out_hw[0] - 1) * strides[0] + 1,
                           j * dilations[1] + (out_hw[1] - 1) * strides[1] + 1, c), (1, *strides, 1))
            for i in range(kh) for j in range(kw)]
    return matmul_last(jnp.concatenate(taps, -1), w.reshape(kh * kw * c, f))


def _pointwise_conv(x, w, strides):
    """An unpadded 1 x 1 convolution as one matrix product over the channels of the strided pixels:
    XLA's CPU convolution computes its kernel gradient ~6.8x slower than the same matrix product
    (8x64x64x16 -> 27, side by side, load ~5.5; benchmarks/bench_layers.py)."""
    return matmul_last(x[:, ::strides[0], ::strides[1]], w[0, 0])


def conv2d(features: int, kernel_size=3, stride=1, padding=0, dilation=1, bias: bool = True,
           w_init=initializers.he_uniform(5 ** 0.5), b_init=initializers.zeros) -> Layer:
    """2-D convolution, NHWC input, HWIO kernel "w" (kh, kw, C_in, features), optional bias "b".

    padding: int, (ph, pw), ((top, bottom), (left, right)), "SAME" or "VALID"; dilation spaces the
    kernel taps (atrous convolution). Output size per axis: (n + pads - d (k - 1) - 1) // s + 1.
    Outputs of at most IM2COL_MAX_PIXELS pixels, and unpadded 1 x 1 kernels, are computed as one
    matmul (the same sums).
    """
    kernel, strides, dilations = _pair(kernel_size), _pair(stride), _pair(dilation)

    def init(key, in_shape):
        h, w, c = in_shape
        pads = _padding_pairs(padding, kernel, dilations, strides, (h, w))
        out_hw = [_out_size(n, p, k, s, d) for n, p, k, s, d in zip((h, w), pads, kernel, strides, dilations)]
        if min(out_hw) < 1:
            raise ValueError(f"conv2d: input {in_shape} too small for kernel {kernel}, padding {pads}")
        k_w, k_b = jax.random.split(key)
        params = {"w": w_init(k_w, (*kernel, c, features))}
        if bias:
            # PyTorch draws conv biases from U(-1/sqrt(fan_in), 1/sqrt(fan_in)); zeros here unless asked.
            params["b"] = b_init(k_b, (features,))
        return (*out_hw, features), params

    def apply(params, x):
        pads = _padding_pairs(padding, kernel, dilations, strides, x.shape[1:3])
        out_hw = [_out_size(n, p, k, s, d) for n, p, k, s, d in zip(x.shape[1:3], pads, kernel, strides, dilations)]
        if kernel == (1, 1) and pads == ((0, 0), (0, 0)):
            y = _pointwise_conv(x, params["w"], strides)
        elif out_hw[0] * out_hw[1] <= IM2COL_MAX_PIXELS:
            y = _im2col_conv(x, params["w"], strides, pads, dilations, out_hw)
        else:
            y = jax.lax.conv_general_dilated(
                x, params["w"], window_strides=strides, padding=pads, rhs_dilation=dilations,
                dimension_numbers=("NHWC", "HWIO", "NHWC"))
        return y + params["b"] if "b" in params else y

    return Layer(init, apply)


def dense(features: int, bias: bool = True, w_init=initializers.he_uniform(5 ** 0.5),
          b_init=initializers.zeros) -> Layer:
    """y = x @ w + b over the last axis; "w" is (D_in, features)."""

    def init(key, in_shape):
        k_w, k_b = jax.random.split(key)
        params = {"w": w_init(k_w, (in_shape[-1], features))}
        if bias:
            params["b"] = b_init(k_b, (features,))
        return (*in_shape[:-1], features), params

    def apply(params, x):
        y = matmul_last(x, params["w"])
        return y + params["b"] if "b" in params else y

    return Layer(init, apply)


def max_pool(window=2, stride=None, padding=0) -> Layer:
    """Max over (window x window) patches of each channel; padded cells never win (-inf)."""
    kernel = _pair(window)
    strides = _pair(stride if stride is not None else window)

    def init(key, in_shape):
        del key
        h, w, c = in_shape
        pads = _padding_pairs(padding, kernel, (1, 1), strides, (h, w))
        out_hw = [_out_size(n, p, k, s, 1) for n, p, k, s in zip((h, w), pads, kernel, strides)]
        return (*out_hw, c), {}

    def apply(params, x):
        del params
        pads = _padding_pairs(padding, kernel, (1, 1), strides, x.shape[1:3])
        return jax.lax.reduce_window(x, -jnp.inf, jax.lax.max, (1, *kernel, 1), (1, *strides, 1),
                                     ((0, 0), *pads, (0, 0)))

    return Layer(init, apply)


def relu() -> Layer:
    return Layer(lambda key, in_shape: (tuple(in_shape), {}), lambda params, x: jax.nn.relu(x))


def lift(layer: Layer) -> Module:
    """A stateless Layer as a Module whose state is {} (and stays {})."""

    def init(key, in_shape):
        shape, params = layer.init(key, in_shape)
        return shape, params, {}

    def apply(params, state, x, *, train: bool):
        del train
        return layer.apply(params, x), state

    return Module(init, apply)


def sequential(named: Sequence[tuple[str, "Layer | Module"]]) -> Module:
    """Layers or Modules applied in order; params and state are {name: ...} (state only for Modules)."""
    names = [name for name, _ in named]
    if len(set(names)) != len(names):
        raise ValueError(f"sequential: duplicate names in {names}")
    modules = [(name, m if isinstance(m, Module) else lift(m)) for name, m in named]

    def init(key, in_shape):
        params, state, shape = {}, {}, tuple(in_shape)
        for (name, module), k in zip(modules, jax.random.split(key, len(modules))):
            shape, params[name], state[name] = module.init(k, shape)
        return shape, params, state

    def apply(params, state, x, *, train: bool):
        new_state = {}
        for name, module in modules:
            x, new_state[name] = module.apply(params[name], state[name], x, train=train)
        return x, new_state

    return Module(init, apply)
