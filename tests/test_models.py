"""rsmp_jax.models: the registry, shapes of every variant, the losses, one jitted RSMPNet (M5) step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rsmp_jax.errors import UserError
from rsmp_jax.graph.dense import relation_bce_dense
from rsmp_jax.classes import VOID
from rsmp_jax.graph.pooling import pool_labels
from rsmp_jax.graph.relation import relation_bce
from rsmp_jax.models import DEFAULTS, VARIANTS, build_model, encoder_decoder
from rsmp_jax.models.losses import pixel_cross_entropy
from rsmp_jax.models.sscnav import (DOWN, UP, _plain, conv_transpose2d, dilated_conv_transpose, ignore_label_cross_entropy,
                                   one_hot_unknown, polyphase_conv_transpose, repeated, sscnav_network)

KEY = jax.random.key(0)
B, H, W, C = 2, 32, 32, 27
WIDTH = 0.125  # channels 8 .. 64: the whole UNet-ResNet18 at toy size
FAST_COMPILE = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}


def make_batch(seed=0):
    rng = np.random.default_rng(seed)
    labels = rng.integers(0, C, (B, H, W)).astype(np.int32)
    observed = rng.uniform(size=(B, H, W)) < 0.5
    probs = rng.dirichlet(np.ones(C) * 0.2, size=(B, H, W))
    probs[~observed] = 1.0 / C  # unobserved cells are uniform
    return {"map": probs.astype(np.float32), "labels": labels, "observed": observed}


def test_registry_names_and_defaults():
    assert set(VARIANTS) == {"no_prediction", "sscnav", "l2m_unet", "m0", "m0_heads", "m0_affinity", "m1", "m2", "m3", "m4", "m5"}
    model = build_model({"name": "m5"})
    assert model.name == "m5" and model.trainable
    assert model.config == {"name": "m5", **DEFAULTS} and model.config["lambda"] == 0.3
    assert not build_model({"name": "no_prediction"}).trainable


@pytest.mark.parametrize("config,message", [
    ({"name": "m9"}, "valid names: no_prediction, sscnav"),
    ({"name": "m5", "widht": 1.0}, "valid keys: name, width"),
    ({}, "needs a 'name'"),
    ({"name": "m5", "lambda": 1.5}, "lambda=1.5"),
    ({"name": "m1", "pooling": "max"}, "one of majority, majority_uniform, average, soft_max"),
    ({"name": "m0", "width": 0}, "width=0"),
    ({"name": "m0", "num_classes": True}, "num_classes=True"),
    ({"name": "m0", "residual_bn_init": "zero"}, "applies only to sscnav, not m0"),
    ({"name": "sscnav", "residual_bn_init": "half"}, "one of one, zero"),
    ({"name": "m0", "input_encoding": "one_hot_unknown"}, "applies only to sscnav, not m0"),
    ({"name": "sscnav", "input_encoding": "one_hot"}, "one of probabilities, one_hot_unknown"),
    ({"name": "m0", "loss_void": "counted"}, "applies only to sscnav, not m0"),
    ({"name": "sscnav", "loss_void": "kept"}, "one of ignored, counted"),
    ({"name": "m0", "body": "released"}, "applies only to m1, m2, m3, m4, m5, not m0"),
    ({"name": "m5", "body": "theirs"}, "one of paper, released, gated"),
    ({"name": "m5", "m_p": "belief"}, "one of input, belief_hard"),
    ({"name": "m2", "m_p": "belief_hard"}, "applies only to m1, m3, m4, m5, not m2"),
    ({"name": "m5", "m_p": "belief_soft", "pooling": "soft_max"}, "needs pooling='majority'"),
    ({"name": "m0", "head_weight": 0.5}, "applies only to m0_heads"),
    ({"name": "m5", "relation": "pairs"}, "one of class, affinity"),
    ({"name": "m5", "relation": "affinity", "m_p": "belief_hard"}, "needs relation='class'"),
])
def test_bad_config_is_a_one_line_user_error(config, message):
    with pytest.raises(UserError, match=message) as err:
        build_model(config)
    assert "\n" not in str(err.value)


def test_bad_input_shape_is_a_user_error():
    model = build_model({"name": "m0", "width": WIDTH})
    with pytest.raises(UserError, match="multiples of 32"):
        model.init(KEY, (48, 64, C))
    with pytest.raises(UserError, match=r"expected \(H, W, 27\)"):
        model.init(KEY, (64, 64, 3))


def abstract_loss(model, batch):
    """Shapes of init and of a training loss, traced but never compiled."""
    params, state = jax.eval_shape(lambda k: model.init(k, (H, W, C)), KEY)
    out = jax.eval_shape(lambda p, s, b: (model.apply(p, s, b["map"], train=True),
                                          model.loss(p, s, b, train=True)), params, state, batch)
    return params, state, out


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_every_variant_shapes(name):
    model = build_model({"name": name, "width": WIDTH})
    batch = make_batch()
    params, state, ((logits, new_state, aux), (loss, (loss_state, metrics))) = abstract_loss(model, batch)
    assert logits.shape == (B, H, W, C) and logits.dtype == jnp.float32
    assert loss.shape == () and jax.tree.structure(new_state) == jax.tree.structure(state)
    options = VARIANTS[name].options
    hooks = params.get("hooks", {})
    expected = ({k for k in ("semantic", "spatial") if options.get(k)} or ({"belief"} if options.get("class_heads") else set())
                or ({"ln", "affinity"} if options.get("affinity_head") else set()))
    blocks = ("layer0", "layer1", "layer2", "layer3", "layer4", "up3", "up2", "up1", "up0", "full")
    blocks = ("up0",) if options.get("affinity_head") else blocks
    assert set(hooks) == (set(blocks) if expected else set())
    assert all(set(p) == expected for p in hooks.values())
    hooked = options.get("semantic") or options.get("class_heads") or options.get("affinity_head")
    assert set(aux) == (set(blocks) if hooked else set())
    optional = {"relation_bce": options.get("semantic_loss"), "head_ce": options.get("class_heads"),
                "affinity_loss": options.get("affinity_head")}
    assert set(metrics) == {"ce", "loss"} | {k for k, used in optional.items() if used}
    assert ("lat0" in params.get("decoder", {})) == (VARIANTS[name].build is encoder_decoder.build)


def test_affinity_m5_keeps_spgrm_alone_at_full_and_its_loss_at_up0():
    model = build_model({"name": "m5", "width": WIDTH, "relation": "affinity"})
    params, _, ((_, _, aux), (_, (_, metrics))) = abstract_loss(model, make_batch())
    assert set(params["hooks"]["full"]) == {"spatial"} and set(params["hooks"]["up0"]) == {"semantic", "spatial"}
    assert set(params["hooks"]["up0"]["semantic"]["affinity"]) == {"wq", "wk"}
    assert aux["up0"]["q"].shape == (B, (H // 2) * (W // 2), C) and "full" not in aux
    assert set(metrics) == {"ce", "loss", "affinity_loss"}


def test_released_body_adds_the_authors_two_pointwise_conv_bn_per_layer():
    """The released code's AE adds, per relationship layer of D channels, two D x D 1x1 convs
    without bias and two batch norms (2 D^2 + 4 D parameters) to what the paper's body has."""
    def count(config):
        params, state = jax.eval_shape(lambda k: build_model(config).init(k, (64, 64, C)), KEY)
        return sum(int(np.prod(leaf.shape)) for leaf in jax.tree.leaves(params)), state

    paper, _ = count({"name": "m5"})
    released, state = count({"name": "m5", "body": "released"})
    channels = (64, 64, 128, 256, 512, 512, 256, 256, 128, 64)  # layer0..layer4, up3..up0, full
    assert paper == 19_680_807 and released - paper == sum(2 * d * d + 4 * d for d in channels) == 1_540_864
    assert all(set(hook) == {"trans_bn", "back_bn"} for hook in state["hooks"].values())


def test_no_prediction_is_the_input_argmax_and_its_cross_entropy():
    model = build_model({"name": "no_prediction"})
    batch = make_batch(1)
    params, state = model.init(KEY, (H, W, C))
    assert params == {} and state == {}
    logits, _, _ = model.apply(params, state, batch["map"], train=False)
    np.testing.assert_array_equal(np.argmax(logits, -1), np.argmax(batch["map"], -1))
    loss, (_, metrics) = model.loss(params, state, batch, train=False)
    p = np.take_along_axis(batch["map"], batch["labels"][..., None], -1)
    np.testing.assert_allclose(loss, -np.mean(np.log(np.maximum(p, 1e-6))), rtol=1e-5)
    assert float(metrics["ce"]) == float(loss)


@pytest.mark.parametrize("scale", [3.0, 1e3])
def test_pixel_cross_entropy_equals_log_softmax_reference_with_gradient(scale):
    """logsumexp minus the label's logit (the fast path) against the float64 -log softmax[label] and
    its gradient (softmax - one-hot) / cells; at logits of 1e3 too (no overflow)."""
    rng = np.random.default_rng(3)
    logits = (rng.normal(size=(B, 4, 4, C)) * scale).astype(np.float32)
    labels = rng.integers(0, C, (B, 4, 4)).astype(np.int32)
    z = logits.astype(np.float64)
    log_probs = z - z.max(-1, keepdims=True)
    log_probs -= np.log(np.exp(log_probs).sum(-1, keepdims=True))
    want = -np.take_along_axis(log_probs, labels[..., None], -1).mean()
    want_grad = (np.exp(log_probs) - np.eye(C)[labels]) / labels.size
    value, grad = jax.value_and_grad(pixel_cross_entropy)(jnp.asarray(logits), jnp.asarray(labels))
    np.testing.assert_allclose(value, want, rtol=1e-5)
    np.testing.assert_allclose(grad, want_grad, atol=1e-6)


@pytest.fixture(scope="module")
def m5_step():
    """One compilation: M5's loss and gradients in training mode, and the dense relationship BCE on
    the last SeGRM's aux."""
    model = build_model({"name": "m5", "width": WIDTH})
    params, state = model.init(KEY, (H, W, C))
    batch = make_batch(2)

    def run(params, state, batch):
        grad_fn = jax.value_and_grad(lambda p: model.loss(p, state, batch, train=True), has_aux=True)
        (loss, (new_state, metrics)), grads = grad_fn(params)
        logits, _, aux = model.apply(params, state, batch["map"], train=True)  # what the loss saw
        m, a_obj = aux["full"]["m"], aux["full"]["a_obj"]
        bce = (relation_bce(m, a_obj, batch["labels"], None, "zero"), relation_bce_dense(m, a_obj, batch["labels"]))
        # eval mode (batch norm on running statistics): two traces agree to float32 rounding there
        _, (_, eval_metrics) = model.loss(params, state, batch, train=False)
        eval_aux = model.apply(params, state, batch["map"], train=False)[2]["full"]
        eval_bce = (eval_metrics["relation_bce"], relation_bce(eval_aux["m"], eval_aux["a_obj"], batch["labels"], None, "zero"))
        return loss, new_state, metrics, grads, logits, m, bce + eval_bce

    # the same program with LLVM's slow optimisations off: half the compile time of a test that
    # runs it once (the numerics are XLA's either way; the tolerances below are float32's)
    compiled = jax.jit(run).lower(params, state, batch).compile(compiler_options=FAST_COMPILE)
    return model, params, state, batch, compiled(params, state, batch)


def test_m5_loss_is_lambda_ce_plus_relation_bce(m5_step):
    model, _, _, _, (loss, _, metrics, _, _, m, (fast_bce, dense_bce, loss_bce_eval, fast_bce_eval)) = m5_step
    lam = model.config["lambda"]
    np.testing.assert_allclose(loss, lam * metrics["ce"] + (1 - lam) * metrics["relation_bce"], rtol=1e-6)
    # the fast relationship loss (hard M_p, class counts) equals the N x N formula on the same aux
    np.testing.assert_allclose(fast_bce, dense_bce, rtol=1e-5)
    # the loss's L_A is the one on the `full` block's aux. Checked in eval mode: in training mode the
    # loss's forward is a second trace whose batch norm over 2 values per channel at the 1 x 1
    # bottleneck amplifies float32 rounding (0.2 % apart on one machine, well inside on another)
    np.testing.assert_allclose(loss_bce_eval, fast_bce_eval, rtol=1e-5)
    np.testing.assert_allclose(metrics["relation_bce"], fast_bce, rtol=1e-2)
    assert 2.0 < float(metrics["ce"]) < 6.0 and np.isfinite(float(loss))
    m = np.asarray(m)  # majority pooling at full resolution: one-hot rows where observed, else zero
    assert set(np.unique(m.sum(-1))) <= {0.0, 1.0} and m.sum() > 0


def test_m5_gradients_reach_every_parameter(m5_step):
    _, params, _, _, (_, _, _, grads, _, _, _) = m5_step
    assert jax.tree.structure(grads) == jax.tree.structure(params)
    norms = {jax.tree_util.keystr(path): float(jnp.linalg.norm(g)) for path, g in jax.tree.leaves_with_path(grads)}
    assert all(np.isfinite(v) for v in norms.values())
    for part in ("['w1']", "['w2']", "['spatial']['theta']", "['semantic']['theta']", "['encoder']", "['head']"):
        assert any(part in k and v > 0 for k, v in norms.items()), part


def test_m5_training_updates_every_batch_norm_statistic(m5_step):
    _, _, state, _, (_, new_state, _, _, logits, _, _) = m5_step
    moved = jax.tree.map(lambda a, b: bool(jnp.any(a != b)), state, new_state)
    assert all(jax.tree.leaves(moved))
    assert logits.shape == (B, H, W, C) and np.isfinite(np.asarray(logits)).all()


@pytest.mark.parametrize("name,m_p", [("m5", "belief_soft"), ("m0_heads", "input")])
def test_class_head_loss_joins_the_cross_entropy(name, m_p):
    """loss = lambda (CE + w head_ce) + (1 - lambda) L_A (M0 + heads: CE + w head_ce), head_ce the mean over
    the ten blocks of each head's cross-entropy against the block's majority labels; traced, not compiled
    (eval_shape) for the structure, then one small eager evaluation of the formula."""
    config = {"name": name, "width": WIDTH, "head_weight": 0.5, **({"m_p": m_p} if name == "m5" else {})}
    model = build_model(config)
    batch = make_batch(3)
    # eagerly, init compiles ~200 small ops (~45 s here); as one program with LLVM's slow passes off, ~10 s
    params, state = jax.jit(lambda k: model.init(k, (H, W, C))).lower(KEY).compile(compiler_options=FAST_COMPILE)(KEY)
    run = lambda p, b: (model.loss(p, state, b, train=False), model.apply(p, state, b["map"], train=False)[2])
    (loss, (_, metrics)), aux = jax.jit(run).lower(params, batch).compile(compiler_options=FAST_COMPILE)(params, batch)
    head_ce = np.mean([pixel_cross_entropy(a["belief"], pool_labels(batch["labels"], a["belief"].shape[1:3], C))
                       for a in aux.values()])
    np.testing.assert_allclose(metrics["head_ce"], head_ce, rtol=1e-5)
    inner = metrics["ce"] + 0.5 * metrics["head_ce"]
    expected = inner if name == "m0_heads" else 0.3 * inner + 0.7 * metrics["relation_bce"]
    np.testing.assert_allclose(loss, expected, rtol=1e-5)
    if name == "m5":  # unobserved nodes take the belief's row: every row of M_p at full resolution is non-zero
        m = np.asarray(aux["full"]["m"])
        assert np.allclose(m.sum(-1), 1.0, atol=1e-5)
        np.testing.assert_allclose(
            metrics["relation_bce"], relation_bce_dense(aux["full"]["m"], aux["full"]["a_obj"], batch["labels"]), rtol=1e-4)


def sscnav_torch_parameters(num_classes):
    """The parameter count of SSCNav's PyTorch ResNet(Bottleneck, DeconvBottleneck, layer_infos) at
    width 1, module by module as its __init__ builds them (BN: weight and bias; no conv biases)."""
    count, channels = num_classes * 64 * 7 * 7 + 2 * 64, 64          # conv1, bn1
    for blocks, out, k, *_ in DOWN:   # downsample conv+bn; first block (k x k); blocks of three 1x1
        count += channels * out + 2 * out + channels * out + k * k * out * out + out * out + 6 * out
        count += (blocks - 1) * (3 * out * out + 6 * out)
        channels = out
    for blocks, out, k, *_ in UP:     # blocks of three 1x1; upsample conv+bn if the width changes; last block
        count += (blocks - 1) * (3 * channels * channels + 6 * channels) + (channels * out + 2 * out) * (channels != out)
        count += channels * out + k * k * out * out + out * out + 6 * out
        channels = out
    return count + (64 * 64 + 9 * 64 * 64 + 64 * 64 + 6 * 64) + 64 * num_classes    # uplayer_top, conv1_1


def test_sscnav_parameter_count_and_its_h8_bottleneck():
    model = build_model({"name": "sscnav"})
    params, state = jax.eval_shape(lambda k: model.init(k, (64, 64, C)), KEY)
    count = sum(int(np.prod(p.shape)) for p in jax.tree.leaves(params))
    assert count == sscnav_torch_parameters(C) == 52_645_888
    assert jax.tree.leaves(params["down3"]["rest"])[0].shape[0] == 23  # 24 blocks: the first + 23 stacked
    sizes, shape = {}, (1, 64, 64, C)
    for stage, parts in sscnav_network(C):  # trace stage by stage: the map size after each
        for part, module in parts:
            shape = jax.eval_shape(lambda p, s, x: module.apply(p, s, x, train=False)[0], params[stage][part],
                                   state[stage][part], jax.ShapeDtypeStruct(shape, jnp.float32)).shape
        sizes[stage] = shape[1]
    assert sizes == {"stem": 32, "pool": 16, "down1": 8, "down2": 8, "down3": 8, "down4": 8, "up1": 8, "up2": 8,
                     "up3": 8, "up4": 16, "up5": 32, "top": 64, "head": 64}


def test_conv_transpose2d_equals_the_scatter_definition():
    """PyTorch's ConvTranspose2d: every input cell adds its kernel-weighted copy at stride s, cropped
    by the padding (our kernel is the spatially flipped one of that definition)."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(2, 3, 4, 5)).astype(np.float32)
    for kernel, stride, padding, output_padding in ((3, 2, 1, 1), (3, 1, 1, 0), (1, 1, 0, 0), (4, 2, 1, 0), (3, 2, 0, 0),
                                                    (5, 3, 2, 1), (2, 3, 0, 2), (4, 2, 3, 1)):
        layer = conv_transpose2d(6, kernel, stride, padding, output_padding)
        out_shape, params = layer.init(KEY, x.shape[1:])
        w = np.asarray(params["w"])[::-1, ::-1]
        full = np.zeros((2, (3 - 1) * stride + kernel + output_padding, (4 - 1) * stride + kernel + output_padding, 6))
        for i, j, a, b in np.ndindex(3, 4, kernel, kernel):
            full[:, i * stride + a, j * stride + b] += x[:, i, j] @ w[a, b]
        want = full[:, padding:padding + out_shape[0], padding:padding + out_shape[1]]
        np.testing.assert_allclose(layer.apply(params, x), want, atol=1e-5)
        assert want.shape[1:] == out_shape


@pytest.mark.parametrize("kernel,stride,padding,output_padding", [(3, 2, 1, 1), (5, 3, 2, 1), (2, 3, 0, 2)])
def test_polyphase_conv_transpose_gradients_equal_the_dilated_convolution(kernel, stride, padding, output_padding):
    """Both input and kernel gradients (SSCNav's stride-2 up stages, an odd stride, and phases no tap reaches)."""
    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.normal(size=(2, 3, 4, 5)), jnp.float32)
    w = jnp.asarray(rng.normal(size=(kernel, kernel, 5, 6)), jnp.float32)
    fast, slow = (lambda x, w, f=f: f(x, w, stride, padding, output_padding)
                  for f in (polyphase_conv_transpose, dilated_conv_transpose))
    y, vjp = jax.vjp(fast, x, w)
    want, vjp_want = jax.vjp(slow, x, w)
    np.testing.assert_allclose(y, want, rtol=1e-5, atol=1e-5)
    g = jnp.asarray(rng.normal(size=y.shape), jnp.float32)
    for a, b in zip(vjp(g), vjp_want(g)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-4)


def test_sscnav_zero_residual_init_starts_every_block_as_its_shortcut():
    """residual_bn_init "zero": bn3's scale starts at 0, so a stack of identity-shortcut blocks maps x
    to leaky(leaky(leaky(x))) at init (train-mode BN); with "one" (PyTorch's default) it does not,
    and the two inits differ only in bn3's scale."""
    x = np.random.default_rng(6).normal(size=(2, 4, 4, 8)).astype(np.float32)
    leaky = lambda v: np.where(v > 0, v, 0.01 * v)
    outs = {}
    for name, scale in (("one", 1.0), ("zero", 0.0)):
        stack = repeated(_plain(8, False, scale), 3)
        _, params, state = stack.init(KEY, x.shape[1:])
        outs[name] = params, np.asarray(stack.apply(params, state, x, train=True)[0])
    (one, y_one), (zero, y_zero) = outs["one"], outs["zero"]
    np.testing.assert_allclose(y_zero, leaky(leaky(leaky(x))), atol=1e-6)
    assert np.abs(y_one - leaky(leaky(leaky(x)))).max() > 0.1
    assert np.all(np.asarray(zero["bn3"]["scale"]) == 0) and np.all(np.asarray(one["bn3"]["scale"]) == 1)
    zero["bn3"]["scale"] = one["bn3"]["scale"]
    jax.tree.map(np.testing.assert_array_equal, zero, one)


def test_sscnav_loss_is_cross_entropy_ignoring_void():
    """SSCNav's CrossEntropyLoss(ignore_index=...) on its "unknown" class, ours void (checked on the
    loss function itself: compiling the 133-block network for one value would take a minute)."""
    assert VARIANTS["sscnav"].options == {"ignore_label": VOID}
    rng = np.random.default_rng(4)
    logits = rng.normal(size=(2, 4, 5, C)).astype(np.float32)
    labels = rng.integers(0, C, (2, 4, 5)).astype(np.int32)
    labels[0, :2] = VOID
    log_p = logits - np.log(np.exp(logits.astype(np.float64)).sum(-1, keepdims=True))
    picked = np.take_along_axis(log_p, labels[..., None], -1)[..., 0]
    np.testing.assert_allclose(ignore_label_cross_entropy(logits, labels, VOID), -picked[labels != VOID].mean(),
                               rtol=1e-5)
    assert float(ignore_label_cross_entropy(logits, np.full_like(labels, VOID), VOID)) == 0.0
    # loss_void "counted" (sscnav_recipe_zero_init_void) passes None: every cell, void included
    np.testing.assert_allclose(ignore_label_cross_entropy(logits, labels, None), -picked.mean(), rtol=1e-5)


def test_one_hot_unknown_is_sscnavs_input_encoding_cell_by_cell():
    """Observed cells (a row that is not exactly uniform) -> one-hot of their argmax; never observed
    (the accumulator's exact 1/C row) -> the unknown channel (void); checked against a loop over cells,
    on float16-stored maps as the dataset holds them."""
    rng = np.random.default_rng(7)
    maps = rng.dirichlet(np.ones(C), size=(2, 5, 6)).astype(np.float16).astype(np.float32)
    observed = rng.random((2, 5, 6)) < 0.6
    maps[~observed] = np.float32(np.float16(1.0 / C))
    maps[0, 0, 0] = np.eye(C)[VOID]  # an observed void cell stays void
    got = np.asarray(one_hot_unknown(jnp.asarray(maps), VOID))
    want = np.zeros_like(maps)
    for index in np.ndindex(*maps.shape[:3]):
        row = maps[index]
        want[index][int(np.argmax(row)) if row.max() > row.min() else VOID] = 1.0
    np.testing.assert_array_equal(got, want)
    assert got[~observed][:, VOID].all() and got.sum(-1).min() == 1.0
