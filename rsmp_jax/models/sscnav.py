"""SSCNav's semantic scene completion network (Liang et al. 2021), built as its released code builds
it (real-stanford/SSCNav: models/ResNet.py, the `layer_infos` of configs/config.json, the loss of
train_cmplt.py), NHWC, for the "SSCNav" row of the paper's Table 3.

    H x W x C ──stem──> H/2 ──max pool──> H/4 ──down1 (stride 2)──> H/8 ── down2..down4, up1..up3
    (stride 1: the bottleneck stays at H/8) ──up4, up5, top (transposed convolutions, stride 2)──>
    H ──1x1 conv──> C logits

| stage  | blocks | channels (width 1) | first / last block                      | out size |
|--------|--------|--------------------|-----------------------------------------|----------|
| stem   |        | 64                 | conv 7x7/2 (no bias), BN, LeakyReLU      | H/2      |
| pool   |        | 64                 | max pool 3x3/2                           | H/4      |
| down1  | 12     | 64                 | first: 3x3 stride 2 + 1x1/2 shortcut     | H/8      |
| down2  | 16     | 128                | first: 3x3 stride 1 + 1x1 shortcut       | H/8      |
| down3  | 24     | 256                | first: 3x3 stride 1 + 1x1 shortcut       | H/8      |
| down4  | 12     | 512                | first: 3x3 stride 1 + 1x1 shortcut       | H/8      |
| up1    | 12     | 512                | last: 3x3 transposed, stride 1           | H/8      |
| up2    | 24     | 256                | last: 3x3 transposed, stride 1           | H/8      |
| up3    | 16     | 128                | last: 3x3 transposed, stride 1           | H/8      |
| up4    | 12     | 64                 | last: 3x3 transposed, stride 2           | H/4      |
| up5    | 4      | 64                 | last: 3x3 transposed, stride 2           | H/2      |
| top    | 1      | 64                 | 3x3 transposed, stride 2                 | H        |
| head   |        | num_classes        | 1x1 conv, no bias                        | H        |

A block is SSCNav's bottleneck without expansion: 1x1 conv, BN, LeakyReLU; k x k conv (down) or
transposed conv (up), BN, LeakyReLU; 1x1 conv, BN; plus the shortcut; LeakyReLU (slope 0.01). As
in the released code only the first block of a down stage and the last of an up stage have the
3x3 kernel: the others are built with the constructors' default kernel_size=1, i.e. three 1x1
convolutions. Down stages always have a 1x1 conv + BN shortcut in their first block; an up block's
shortcut is 1x1 conv + BN where the channel count changes, then bilinear resizing (align_corners)
to the block's output size. No convolution has a bias; weights start from PyTorch's defaults (the
released training script defines a N(0, 0.02) init but never applies it). `residual_bn_init`
"zero" (our deviation, docs/models.md) starts the scale of every block's last BN (bn3) at 0 instead
of 1 (Goyal et al. 2017; torchvision's zero_init_residual), so each block starts as its shortcut: at
PyTorch's init the gradient norm is ~5e7 at the stem against ~3 at the head, with it ~5 and ~0.7.

The repeated 1x1 blocks of a stage share one shape, so their parameters are stacked along a
leading axis and run by `jax.lax.scan`: one compiled body per stage, not 133 blocks.

`input_encoding` "one_hot_unknown" (variant `sscnav_recipe`) feeds the network SSCNav's input instead
of our probability map: its dataloader gives a one-hot of the observed class with one channel,
"unknown", for every cell that is not one of its classes (never seen, or seen and unlabelled; the
same index its loss ignores). Ours is void's channel (id 0, the label the loss ignores): a cell whose
row is exactly uniform (never observed: the accumulator writes 1/C there) or whose argmax is void gets
void's one-hot, any other cell the one-hot of its argmax. "probabilities" (default) feeds the map.

The loss is SSCNav's: per-cell cross-entropy over the cells whose truth is not `ignore_label`
(train_cmplt.py: CrossEntropyLoss(ignore_index=num_channels - 1), its "unknown" channel; ours is
void, id 0); `loss_void` "counted" (our deviation, variant `sscnav_recipe_zero_init_void`) counts the
void cells too, as every other row's loss does, so the network can learn to predict void, which the
paper's metric scores and SSCNav's own never does. params/state: {"stem", "down1".."down4",
"up1".."up5", "top", "head"}, each stage {"first"|"last": block, "rest": stacked blocks}.
"""

import jax
import jax.numpy as jnp

from rsmp_jax.models.model import Model, check_input_shape, check_maps
from rsmp_jax.nn import init as initializers
from rsmp_jax.nn.layers import Layer, Module, conv2d, lift, max_pool, sequential
from rsmp_jax.nn.norm import batch_norm
from rsmp_jax.nn.resize import resize_bilinear
from rsmp_jax.nn.resnet import scaled

# configs/config.json "layer_infos" of SSCNav's completion runs
STEM = (64, 7, 2, 3)                      # channels, kernel, stride, padding
POOL = (3, 2, 1)                          # kernel, stride, padding
DOWN = ((12, 64, 3, 2, 1, 1), (16, 128, 3, 1, 1, 1), (24, 256, 3, 1, 1, 1), (12, 512, 3, 1, 1, 1))
#        blocks, channels, kernel, stride, padding, dilation
UP = ((12, 512, 3, 1, 1, 0, 1), (24, 256, 3, 1, 1, 0, 1), (16, 128, 3, 1, 1, 0, 1),
      (12, 64, 3, 2, 1, 1, 1), (4, 64, 3, 2, 1, 1, 1))
#      blocks, channels, kernel, stride, padding, output padding, dilation
TOP = (3, 2, 1, 1)                        # kernel, stride, padding, output padding
DOWNSAMPLING = 8
LEAKY_SLOPE = 0.01
RESIDUAL_BN_INITS = {"one": 1.0, "zero": 0.0}  # residual_bn_init -> each block's last BN starting scale
INPUT_ENCODINGS = ("probabilities", "one_hot_unknown")
LOSS_VOID = ("ignored", "counted")  # loss_void: SSCNav's (void left out of the loss) or every cell counted


def conv_transpose2d(features: int, kernel: int, stride: int = 1, padding: int = 0, output_padding: int = 0) -> Layer:
    """PyTorch's ConvTranspose2d (no bias, dilation 1), NHWC, HWIO kernel "w" (the spatially flipped
    one of PyTorch's definition). Out size: (n - 1) stride - 2 padding + kernel + output_padding.
    Init: PyTorch's default, U(+-1/sqrt(features k^2)) (its fan_in is the transposed weight's second
    axis). Computed as `polyphase_conv_transpose`: the sums of the convolution of the stride-dilated
    input without its multiplications by the inserted zeros (1 - 1/stride^2 of them)."""
    draw = initializers.he_uniform(5 ** 0.5)

    def init(key, in_shape):
        h, w, c = in_shape
        out_hw = [(n - 1) * stride - 2 * padding + kernel + output_padding for n in (h, w)]
        return (*out_hw, features), {"w": jnp.swapaxes(draw(key, (kernel, kernel, features, c)), 2, 3)}

    def apply(params, x):
        return polyphase_conv_transpose(x, params["w"], stride, padding, output_padding)

    return Layer(init, apply)


def dilated_conv_transpose(x, w, stride: int, padding: int, output_padding: int):
    """The transposed convolution as XLA's convolution of the input dilated by `stride`
    (x (B, h, w, C), w (k, k, C, F) -> (B, H, W, F)); the reference of `polyphase_conv_transpose`."""
    k = w.shape[0]
    pads = ((k - 1 - padding, k - 1 - padding + output_padding),) * 2
    return jax.lax.conv_general_dilated(x, w, (1, 1), pads, lhs_dilation=(stride, stride),
                                        dimension_numbers=("NHWC", "HWIO", "NHWC"))


def _phase_taps(k: int, stride: int, padding: int, phase: int) -> tuple[slice, int, int]:
    """The kernel taps that reach outputs o = stride m + phase (a slice: every stride-th tap), how many,
    and the input offset of the first: output o reads the dilated input at o + tap - (k - 1 - padding),
    a real cell where that is a multiple of stride, namely cell m + offset + j for the j-th tap."""
    first = next((t for t in range(k) if (phase + t - (k - 1 - padding)) % stride == 0), k)
    count = len(range(first, k, stride))
    return slice(first, k, stride), count, (phase + first - (k - 1 - padding)) // stride


def polyphase_conv_transpose(x, w, stride: int, padding: int, output_padding: int):
    """The transposed convolution as stride^2 stride-1 convolutions at the input's resolution, one per
    output phase (row and column index mod stride) with the kernel taps that reach it, interleaved
    (x (B, h, w, C), w (k, k, C, F) -> (B, H, W, F); equal to `dilated_conv_transpose`)."""
    if stride == 1:
        return dilated_conv_transpose(x, w, 1, padding, output_padding)
    b, h, wd, _ = x.shape
    k, f = w.shape[0], w.shape[-1]
    out = [(n - 1) * stride - 2 * padding + k + output_padding for n in (h, wd)]
    length = [-(-n // stride) for n in out]  # outputs per phase and axis (the last phases' extra one is cropped)
    rows = []
    for py in range(stride):
        row = []
        for px in range(stride):
            (sy, ny, oy), (sx, nx, ox) = (_phase_taps(k, stride, padding, p) for p in (py, px))
            if ny == 0 or nx == 0:
                row.append(jnp.zeros((b, *length, f), x.dtype))  # no tap reaches this phase
                continue
            pads = [(-o, n_out - 1 + o + taps - n, 0) for o, taps, n_out, n in ((oy, ny, length[0], h), (ox, nx, length[1], wd))]
            row.append(jax.lax.conv_general_dilated(jax.lax.pad(x, jnp.zeros((), x.dtype), ((0, 0, 0), *pads, (0, 0, 0))),
                                                    w[sy, sx], (1, 1), "VALID", dimension_numbers=("NHWC", "HWIO", "NHWC")))
        rows.append(jnp.stack(row, 3).reshape(b, length[0], length[1] * stride, f))  # columns interleaved
    y = jnp.stack(rows, 2).reshape(b, length[0] * stride, length[1] * stride, f)
    return y[:, :out[0], :out[1]]


def conv1x1(features: int, stride: int = 1) -> Layer:
    """A 1x1 convolution without bias (PyTorch's default init; conv2d computes it as a matrix product)."""
    return conv2d(features, 1, stride, bias=False)


def _leaky(x):
    return jax.nn.leaky_relu(x, LEAKY_SLOPE)


def bottleneck(features: int, middle: Layer, shortcut: Layer | None, resize: bool = False,
               last_scale: float = 1.0) -> Module:
    """leaky(bn3(conv3(leaky(bn2(middle(leaky(bn1(conv1(x)))))))) + shortcut(x)), conv1/conv3 1x1.
    shortcut: None (identity) or a conv whose output gets its own BN; resize: bilinear to the output
    size; last_scale: bn3's starting scale."""
    convs = {"conv1": conv1x1(features), "conv2": middle, "conv3": conv1x1(features)}
    bn = batch_norm()

    def init(key, in_shape):
        params, state = {}, {}
        shape = tuple(in_shape)
        for name, k in zip(("conv1", "conv2", "conv3"), jax.random.split(key, 3)):
            shape, params[name] = convs[name].init(k, shape)
            _, params[f"bn{name[-1]}"], state[f"bn{name[-1]}"] = bn.init(None, shape)
        params["bn3"]["scale"] = params["bn3"]["scale"] * last_scale
        if shortcut is not None:
            short_shape, params["short"] = shortcut.init(jax.random.fold_in(key, 3), in_shape)
            _, params["short_bn"], state["short_bn"] = bn.init(None, short_shape)
        return shape, params, state

    def apply(params, state, x, *, train: bool):
        new_state, y = {}, x
        for name in ("conv1", "conv2", "conv3"):
            bn_name = f"bn{name[-1]}"
            y, new_state[bn_name] = bn.apply(params[bn_name], state[bn_name], convs[name].apply(params[name], y),
                                             train=train)
            if name != "conv3":
                y = _leaky(y)
        identity = x
        if shortcut is not None:
            identity, new_state["short_bn"] = bn.apply(params["short_bn"], state["short_bn"],
                                                       shortcut.apply(params["short"], x), train=train)
        if resize and identity.shape[1:3] != y.shape[1:3]:
            identity = resize_bilinear(identity, y.shape[1:3])
        return _leaky(y + identity), new_state

    return Module(init, apply)


def repeated(block: Module, count: int) -> Module:
    """`count` copies of a shape-preserving block, parameters stacked on a leading axis, run by scan."""

    def init(key, in_shape):
        shapes = [block.init(k, in_shape) for k in jax.random.split(key, count)]
        stack = lambda i: jax.tree.map(lambda *a: jnp.stack(a), *[s[i] for s in shapes])
        return tuple(in_shape), stack(1), stack(2)

    def apply(params, state, x, *, train: bool):
        def body(y, layer):
            return block.apply(*layer, y, train=train)

        return jax.lax.scan(body, x, (params, state))

    return Module(init, apply)


def _plain(features: int, up: bool, last_scale: float) -> Module:
    """The repeated block of a stage: three 1x1 convolutions (the released code's kernel_size=1 default;
    a 1x1 transposed convolution with as many inputs as outputs is a 1x1 convolution)."""
    return bottleneck(features, conv1x1(features), None, resize=up, last_scale=last_scale)


def _down_stage(info, c, last_scale: float) -> tuple[list, int]:
    blocks, channels, kernel, stride, padding, dilation = info
    out = c(channels)
    first = bottleneck(out, conv2d(out, kernel, stride, padding, dilation, bias=False),
                       conv1x1(out, stride), last_scale=last_scale)
    return [("first", first), ("rest", repeated(_plain(out, False, last_scale), blocks - 1))], out


def _up_stage(in_channels: int, info, c, last_scale: float) -> tuple[list, int]:
    blocks, channels, kernel, stride, padding, output_padding, _ = info
    out = c(channels)
    shortcut = conv1x1(out) if out != in_channels else None
    last = bottleneck(out, conv_transpose2d(out, kernel, stride, padding, output_padding), shortcut, resize=True,
                      last_scale=last_scale)
    return [("rest", repeated(_plain(in_channels, True, last_scale), blocks - 1)), ("last", last)], out


def sscnav_network(num_classes: int, width: float = 1.0, last_scale: float = 1.0) -> list:
    """[(stage name, [(part name, Module)])] in order; last_scale: every block's bn3 starting scale."""
    c = lambda n: scaled(n, width)
    channels, kernel, stride, padding = STEM
    leaky = Layer(lambda key, in_shape: (tuple(in_shape), {}), lambda params, x: _leaky(x))
    stages = [("stem", [("stem", sequential([("conv", conv2d(c(channels), kernel, stride, padding, bias=False)),
                                             ("bn", batch_norm()), ("leaky", leaky)]))]),
              ("pool", [("pool", lift(max_pool(*POOL)))])]
    current = c(channels)
    for i, info in enumerate(DOWN, start=1):
        parts, current = _down_stage(info, c, last_scale)
        stages.append((f"down{i}", parts))
    for i, info in enumerate(UP, start=1):
        parts, current = _up_stage(current, info, c, last_scale)
        stages.append((f"up{i}", parts))
    kernel, stride, padding, output_padding = TOP
    top = bottleneck(current, conv_transpose2d(current, kernel, stride, padding, output_padding), None, resize=True,
                     last_scale=last_scale)
    stages += [("top", [("last", top)]), ("head", [("head", lift(conv2d(num_classes, 1, bias=False)))])]
    return stages


def one_hot_unknown(maps, unknown: int):
    """(B, H, W, C) probabilities -> (B, H, W, C) one-hot of each cell's argmax, channel `unknown` where
    the row is exactly uniform (a cell never observed), SSCNav's input encoding."""
    observed = jnp.max(maps, -1) > jnp.min(maps, -1)
    label = jnp.where(observed, jnp.argmax(maps, -1), unknown)
    return jax.nn.one_hot(label, maps.shape[-1], dtype=maps.dtype)


def ignore_label_cross_entropy(logits, labels, ignore: int | None):
    """Mean over the cells whose label is not `ignore` (every cell if None) of -log softmax(logits)[label]
    (0 if none)."""
    log_probs = jax.nn.log_softmax(logits.astype(jnp.float32), -1)
    picked = jnp.take_along_axis(log_probs, labels[..., None].astype(jnp.int32), -1)[..., 0]
    keep = labels != ignore if ignore is not None else jnp.ones(labels.shape, bool)
    return -jnp.sum(jnp.where(keep, picked, 0.0)) / jnp.maximum(jnp.sum(keep), 1)


def build(config: dict, *, ignore_label: int) -> Model:
    name, classes = config["name"], config["num_classes"]
    stages = sscnav_network(classes, config["width"], RESIDUAL_BN_INITS[config["residual_bn_init"]])
    encode = (lambda maps: one_hot_unknown(maps, ignore_label)) if config["input_encoding"] == "one_hot_unknown" \
        else (lambda maps: maps)
    loss_ignores = ignore_label if config["loss_void"] == "ignored" else None

    def init(key, input_shape):
        shape = check_input_shape(name, input_shape, classes, DOWNSAMPLING)
        params, state = {}, {}
        for (stage, parts), k in zip(stages, jax.random.split(key, len(stages))):
            params[stage], state[stage] = {}, {}
            for (part, module), kk in zip(parts, jax.random.split(k, len(parts))):
                shape, params[stage][part], state[stage][part] = module.init(kk, shape)
        return params, state

    def apply(params, state, maps, *, train: bool):
        check_maps(name, maps, classes)
        new_state, y = {}, encode(maps)
        for stage, parts in stages:
            new_state[stage] = {}
            for part, module in parts:
                y, new_state[stage][part] = module.apply(params[stage][part], state[stage][part], y, train=train)
        return y.astype(jnp.float32), new_state, {}

    def loss(params, state, batch, *, train: bool):
        logits, new_state, _ = apply(params, state, batch["map"], train=train)
        ce = ignore_label_cross_entropy(logits, batch["labels"], loss_ignores)
        return ce, (new_state, {"ce": ce, "loss": ce})

    return Model(name, config, True, init, apply, loss)
