"""L2M's ResNetUNet (Georgakis et al. 2021, after usuyama/pytorch-unet), NHWC.

    net = resnet_unet(num_classes=27, width=1.0, hooks=None)
    out_shape, params, state = net.init(key, (H, W, C_in))           # H, W multiples of 32
    logits, new_state, aux = net.apply(params, state, x, train=True)  # x (B, H, W, C_in)

Encoder: ResNet-18 stages layer0..layer4 (`rsmp_jax.nn.resnet`), at strides 2, 4, 8, 16, 32.
Decoder (L2M): lateral 1x1 conv-BN-ReLU on every encoder output; at each scale the
decoder map is upsampled x2 (bilinear, align_corners) and concatenated with the lateral of the
same resolution, then a 3x3 conv-BN-ReLU (L2M's convrelu is Conv2d -> BatchNorm2d -> ReLU):

| block | input                                 | out channels (width 1) | resolution |
|-------|---------------------------------------|------------------------|------------|
| up3   | up(lat4(layer4)) ++ lat3(layer3)      | 512                    | H/16       |
| up2   | up(up3) ++ lat2(layer2)               | 256                    | H/8        |
| up1   | up(up2) ++ lat1(layer1)               | 256                    | H/4        |
| up0   | up(up1) ++ lat0(layer0)               | 128                    | H/2        |
| full  | up(up0) ++ orig1(orig0(x))            | 64                     | H          |
| head  | 1x1 conv of full                      | num_classes            | H          |

orig0, orig1 are the full-resolution branch (3x3 conv-BN-ReLU, 64 channels each).

hooks: optional `hooks(block_name) -> BlockHook | None`, asked once for each of the ten blocks
layer0..layer4, up3..up0, full; a hook is initialised with that block's feature shape and runs on that block's output (before any
lateral or upsampling): `x, hook_state, hook_aux = hook.apply(params, state, x, inputs, train=...)`
where `inputs` is the network input. The Relationship Reasoning Layers are such hooks. params read
{"encoder": {"layer0": ...}, "decoder": {"lat0": ..., "up3": ..., "head": ...}, "hooks": {block: ...}},
state likewise ({"encoder": ..., "decoder": {block: batch-norm statistics}, "hooks": ...}); aux is {block: hook_aux} for the hooks whose aux
is not empty.
"""

from typing import Callable

import jax
import jax.numpy as jnp

from rsmp_jax.nn.layers import BlockHook, Module, conv2d
from rsmp_jax.nn.norm import batch_norm
from rsmp_jax.nn.resize import resize_bilinear
from rsmp_jax.nn.resnet import resnet18_stages, scaled

ENCODER_BLOCKS = ("layer0", "layer1", "layer2", "layer3", "layer4")
DECODER_BLOCKS = ("up3", "up2", "up1", "up0", "full")
# decoder block -> (encoder block it joins, out channels at width 1)
_UP = {"up3": ("layer3", 512), "up2": ("layer2", 256), "up1": ("layer1", 256), "up0": ("layer0", 128)}
_LATERAL = {"layer0": 64, "layer1": 64, "layer2": 128, "layer3": 256, "layer4": 512}
DOWNSAMPLING = 32


def conv_relu(features: int, kernel: int, padding: int) -> Module:
    """L2M's convrelu: conv (PyTorch's default init, with bias), batch norm, ReLU.
    params {"conv": {"w", "b"}, "bn": {"scale", "bias"}}; state: the batch norm's {"mean", "var"}."""
    conv, bn = conv2d(features, kernel, 1, padding), batch_norm()

    def init(key, in_shape):
        shape, conv_params = conv.init(key, in_shape)
        _, bn_params, bn_state = bn.init(None, shape)
        return shape, {"conv": conv_params, "bn": bn_params}, bn_state

    def apply(params, state, x, *, train: bool):
        y, new_state = bn.apply(params["bn"], state, conv.apply(params["conv"], x), train=train)
        return jax.nn.relu(y), new_state

    return Module(init, apply)


def _upsample2(x):
    return resize_bilinear(x, (2 * x.shape[1], 2 * x.shape[2]))


def resnet_unet(num_classes: int, width: float = 1.0,
                hooks: Callable[[str], "BlockHook | None"] | None = None) -> Module:
    c = lambda n: scaled(n, width)
    encoder = resnet18_stages(width)
    layers = {"up3": conv_relu(c(512), 3, 1), "up2": conv_relu(c(256), 3, 1),
              "up1": conv_relu(c(256), 3, 1), "up0": conv_relu(c(128), 3, 1),
              "full": conv_relu(c(64), 3, 1),
              "orig0": conv_relu(c(64), 3, 1), "orig1": conv_relu(c(64), 3, 1),
              **{f"lat{name[-1]}": conv_relu(c(ch), 1, 0) for name, ch in _LATERAL.items()}}
    head = conv2d(num_classes, 1, 1, 0)
    hook_of = {name: hooks(name) for name in ENCODER_BLOCKS + DECODER_BLOCKS} if hooks else {}
    hook_of = {name: hook for name, hook in hook_of.items() if hook is not None}

    def init(key, in_shape):
        h, w, _ = in_shape
        if h % DOWNSAMPLING or w % DOWNSAMPLING:
            raise ValueError(f"resnet_unet: map size {h}x{w} must be a multiple of {DOWNSAMPLING}")
        keys = iter(jax.random.split(key, 32))
        params = {"encoder": {}, "decoder": {}, "hooks": {}}
        state = {"encoder": {}, "decoder": {}, "hooks": {}}
        shapes = {}

        def add_hook(name, shape):
            if name in hook_of:
                params["hooks"][name], state["hooks"][name] = hook_of[name].init(next(keys), shape, tuple(in_shape))

        def dec(name, shape):
            shape, params["decoder"][name], state["decoder"][name] = layers[name].init(next(keys), shape)
            return shape

        shape = tuple(in_shape)
        for name, stage in encoder:
            shape, params["encoder"][name], state["encoder"][name] = stage.init(next(keys), shape)
            add_hook(name, shape)
            shapes[name] = shape
        shapes = {name: dec(f"lat{name[-1]}", s) for name, s in shapes.items()}
        full_shape = dec("orig1", dec("orig0", tuple(in_shape)))
        shape = shapes["layer4"]
        for name, (joins, _) in _UP.items():
            shape = dec(name, (2 * shape[0], 2 * shape[1], shape[2] + shapes[joins][2]))
            add_hook(name, shape)
        shape = (2 * shape[0], 2 * shape[1], shape[2] + full_shape[2])
        shape = dec("full", shape)
        add_hook("full", shape)
        shape, params["decoder"]["head"] = head.init(next(keys), shape)
        return shape, params, state

    def apply(params, state, x, *, train: bool):
        new_state = {"encoder": {}, "decoder": {}, "hooks": {}}
        aux = {}

        def hooked(name, y):
            if name not in hook_of:
                return y
            y, new_state["hooks"][name], hook_aux = hook_of[name].apply(
                params["hooks"][name], state["hooks"][name], y, x, train=train)
            if hook_aux:
                aux[name] = hook_aux
            return y

        def dec(name, y):
            y, new_state["decoder"][name] = layers[name].apply(params["decoder"][name], state["decoder"][name],
                                                               y, train=train)
            return y

        feats, y = {}, x
        for name, stage in encoder:
            y, new_state["encoder"][name] = stage.apply(params["encoder"][name], state["encoder"][name],
                                                        y, train=train)
            y = feats[name] = hooked(name, y)
        feats = {name: dec(f"lat{name[-1]}", f) for name, f in feats.items()}
        y = feats["layer4"]
        for name, (joins, _) in _UP.items():
            y = hooked(name, dec(name, jnp.concatenate([_upsample2(y), feats[joins]], -1)))
        y = jnp.concatenate([_upsample2(y), dec("orig1", dec("orig0", x))], -1)
        y = hooked("full", dec("full", y))
        return head.apply(params["decoder"]["head"], y), new_state, aux

    return Module(init, apply)
