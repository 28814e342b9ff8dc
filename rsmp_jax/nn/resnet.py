"""ResNet-18 (He et al. 2016, BasicBlock, torchvision's layout) as named stages, NHWC.

`resnet18_stages(width)` returns [(name, Module)] for the five blocks that L2M's ResNetUNet taps:

| stage  | layers                                  | channels (width 1) | stride to input |
|--------|-----------------------------------------|--------------------|-----------------|
| layer0 | conv 7x7/2 (no bias), batch norm, ReLU  | 64                 | 2               |
| layer1 | max pool 3x3/2, 2 BasicBlocks           | 64                 | 4               |
| layer2 | 2 BasicBlocks, the first with stride 2  | 128                | 8               |
| layer3 | 2 BasicBlocks, the first with stride 2  | 256                | 16              |
| layer4 | 2 BasicBlocks, the first with stride 2  | 512                | 32              |

The stem takes whatever channel count its input has (27 class probabilities for maps).
`width` multiplies every channel count (rounded, at least 1), for small CPU configurations.
Convolutions use torchvision's init (Kaiming normal, fan_out); batch-norm scale 1, bias 0.
A BasicBlock's params read {"conv1": {"w"}, "bn1": {"scale", "bias"}, "conv2", "bn2"[, "down_conv",
"down_bn"]} and its state {"bn1": {"mean", "var"}, ...}.
"""

import jax

from rsmp_jax.nn import init as initializers
from rsmp_jax.nn.layers import Module, conv2d, max_pool, relu, sequential
from rsmp_jax.nn.norm import batch_norm

CONV_INIT = initializers.he_normal("fan_out")


def scaled(channels: int, width: float) -> int:
    return max(1, int(round(channels * width)))


def basic_block(features: int, stride: int = 1) -> Module:
    """relu(bn2(conv2(relu(bn1(conv1(x))))) + shortcut(x)); the shortcut is 1x1 conv + bn when the
    stride or the channel count changes, else the identity."""
    conv1 = conv2d(features, 3, stride, 1, bias=False, w_init=CONV_INIT)
    conv2 = conv2d(features, 3, 1, 1, bias=False, w_init=CONV_INIT)
    down_conv = conv2d(features, 1, stride, 0, bias=False, w_init=CONV_INIT)
    bn = batch_norm()

    def init(key, in_shape):
        k1, k2, k3 = jax.random.split(key, 3)
        params, state = {}, {}
        shape, params["conv1"] = conv1.init(k1, in_shape)
        _, params["bn1"], state["bn1"] = bn.init(None, shape)
        out_shape, params["conv2"] = conv2.init(k2, shape)
        _, params["bn2"], state["bn2"] = bn.init(None, out_shape)
        if stride != 1 or in_shape[-1] != features:
            _, params["down_conv"] = down_conv.init(k3, in_shape)
            _, params["down_bn"], state["down_bn"] = bn.init(None, out_shape)
        return out_shape, params, state

    def apply(params, state, x, *, train: bool):
        new_state = {}
        y, new_state["bn1"] = bn.apply(params["bn1"], state["bn1"], conv1.apply(params["conv1"], x), train=train)
        y, new_state["bn2"] = bn.apply(params["bn2"], state["bn2"],
                                       conv2.apply(params["conv2"], jax.nn.relu(y)), train=train)
        if "down_conv" in params:
            x, new_state["down_bn"] = bn.apply(params["down_bn"], state["down_bn"],
                                               down_conv.apply(params["down_conv"], x), train=train)
        return jax.nn.relu(y + x), new_state

    return Module(init, apply)


def resnet18_stages(width: float = 1.0) -> list[tuple[str, Module]]:
    c = lambda n: scaled(n, width)
    return [
        ("layer0", sequential([
            ("conv1", conv2d(c(64), 7, 2, 3, bias=False, w_init=CONV_INIT)),
            ("bn1", batch_norm()),
            ("relu", relu()),
        ])),
        ("layer1", sequential([
            ("maxpool", max_pool(3, 2, 1)),
            ("block0", basic_block(c(64))),
            ("block1", basic_block(c(64))),
        ])),
        ("layer2", sequential([("block0", basic_block(c(128), 2)), ("block1", basic_block(c(128)))])),
        ("layer3", sequential([("block0", basic_block(c(256), 2)), ("block1", basic_block(c(256)))])),
        ("layer4", sequential([("block0", basic_block(c(512), 2)), ("block1", basic_block(c(512)))])),
    ]
