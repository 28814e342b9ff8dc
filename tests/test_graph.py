"""rsmp_jax.graph: every fast path equals the dense N x N formula, values and gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rsmp_jax.eval.knockout import knocked_out, knockout_settings
from rsmp_jax.graph.belief import class_head
from rsmp_jax.graph.affinity import affinity_loss
from rsmp_jax.graph.dense import affinity_loss_dense, relation_bce_dense, semantic_propagate_dense, spatial_propagate_dense
from rsmp_jax.graph.pooling import MODES, pool_labels, pool_map
from rsmp_jax.graph.propagate import semantic_propagate, spatial_propagate
from rsmp_jax.graph.reasoning import relationship_layer
from rsmp_jax.graph.relation import relation_bce
from rsmp_jax.nn.norm import layer_norm_apply

C, D = 6, 5
ATOL = 2e-5


def inputs(h, w, seed=0, b=2):
    """Maps: soft, hard (one-hot or zero rows, ~30% zero), uniform (the hard map with 1/C for its
    zero rows); logits table, values, labels (numpy, so that making them compiles nothing)."""
    rng = np.random.default_rng(seed)
    logits = 2.0 * rng.normal(size=(b, h, w, C))
    soft = np.exp(logits) / np.exp(logits).sum(-1, keepdims=True)
    hard = np.eye(C)[rng.integers(0, C, (b, h, w))] * (rng.uniform(size=(b, h, w, 1)) > 0.3)
    a_obj = 3.0 * rng.normal(size=(b, C, C))
    v = rng.normal(size=(b, h, w, D))
    labels = rng.integers(0, C, (b, h, w)).astype(np.int32)
    f32 = lambda a: a.astype(np.float32)
    uniform = hard + (1.0 - hard.sum(-1, keepdims=True)) / C
    return {"soft": f32(soft), "hard": f32(hard), "uniform": f32(uniform)}, f32(a_obj), f32(v), labels


def value_and_grads(f, argnums):
    """jit(x -> (f(x), grad of sum(cos-weights * f))): one compilation per case for value and gradient."""

    def run(*args):
        out = f(*args)
        weights = jnp.cos(jnp.arange(out.size, dtype=jnp.float32)).reshape(out.shape)
        return out, jax.grad(lambda *a: jnp.sum(weights * f(*a)), argnums)(*args)

    return jax.jit(run)


def assert_same(fast, dense, args, argnums, atol=ATOL, grad_tol=1e-4):
    got, got_grads = value_and_grads(fast, argnums)(*args)
    want, want_grads = value_and_grads(dense, argnums)(*args)
    np.testing.assert_allclose(got, want, atol=atol, rtol=1e-5)
    for g, w in zip(got_grads, want_grads):
        np.testing.assert_allclose(g, w, atol=grad_tol, rtol=grad_tol)


@pytest.mark.parametrize("h,w,temperature", [(5, 7, 1.0), (8, 8, 0.5), (1, 6, 2.0)])
def test_spatial_propagate_equals_dense_with_gradients(h, w, temperature):
    _, _, v, _ = inputs(h, w)
    assert_same(lambda x: spatial_propagate(x, temperature), lambda x: spatial_propagate_dense(x, temperature),
                (v,), (0,))


# (map kind, hard rows (the class-pooled path), block, h, w) — block None on a small map is the dense path
@pytest.mark.parametrize("kind,hard,block,h,w", [
    ("soft", None, None, 6, 9), ("soft", None, 7, 6, 9), ("soft", None, 16, 8, 8), ("soft", None, 64, 5, 7),
    ("hard", None, None, 8, 8), ("hard", None, 5, 6, 9), ("hard", "zero", None, 6, 9), ("hard", "zero", None, 8, 8),
    ("uniform", None, 8, 6, 9), ("uniform", "uniform", None, 6, 9), ("uniform", "uniform", None, 8, 8)])
def test_semantic_propagate_equals_dense_with_gradients(kind, hard, block, h, w):
    maps, a_obj, v, _ = inputs(h, w, seed=h)
    argnums = (1, 2) if hard else (0, 1, 2)  # the class-pooled path is exact only on hard maps
    assert_same(lambda *a: semantic_propagate(*a, block=block, hard=hard), semantic_propagate_dense,
                (maps[kind], a_obj, v), argnums)


@pytest.mark.parametrize("kind,hard", [("hard", "zero"), ("uniform", "uniform")])
def test_class_pooled_path_survives_extreme_logits(kind, hard):
    maps, a_obj, v, _ = inputs(4, 4, seed=7)
    # 60x larger logits overflow exp without the shift; the gradient must stay finite too
    assert_same(lambda *a: semantic_propagate(*a, hard=hard), semantic_propagate_dense,
                (maps[kind], 60.0 * a_obj, v), (1, 2), atol=1e-4, grad_tol=1e-3)
    other = np.zeros_like(maps["hard"]) + (0.0 if hard == "zero" else 1.0 / C)  # no row one-hot: uniform attention
    np.testing.assert_allclose(semantic_propagate(other, a_obj, v, hard=hard),
                               np.broadcast_to(v.mean((1, 2), keepdims=True), v.shape), atol=1e-5)


@pytest.mark.parametrize("kind,hard,block,h,w", [
    ("soft", None, None, 5, 7), ("soft", None, 4, 8, 8), ("soft", None, 13, 5, 7),
    ("hard", None, 8, 8, 8), ("hard", "zero", None, 5, 7), ("uniform", "uniform", None, 5, 7),
    ("uniform", None, 6, 5, 7)])
def test_relation_bce_equals_dense_with_gradients(kind, hard, block, h, w):
    maps, a_obj, _, labels = inputs(h, w, seed=w)
    argnums = (1,) if hard else (0, 1)
    assert_same(lambda m, a: relation_bce(m, a, labels, block=block, hard=hard),
                lambda m, a: relation_bce_dense(m, a, labels), (maps[kind], a_obj), argnums,
                atol=1e-6, grad_tol=1e-5)


def test_pool_map_modes_equal_loops():
    rng = np.random.default_rng(0)
    fine = rng.dirichlet(np.ones(C) * 0.3, size=(2, 8, 6)).astype(np.float32)
    fine[rng.uniform(size=(2, 8, 6)) < 0.4] = 1.0 / C  # unobserved cells are uniform
    fine[0, :4, :3] = 1.0 / C                          # a coarse cell with nothing observed
    pool = jax.jit(pool_map, static_argnums=(1, 2))
    got = {mode: np.asarray(pool(fine, (2, 3), mode)) for mode in MODES}
    for b, i, j in np.ndindex(2, 2, 3):
        patch = fine[b, 4 * i:4 * i + 4, 2 * j:2 * j + 2].reshape(-1, C)
        observed = patch.max(1) - patch.min(1) > 1e-4
        votes = np.bincount(patch.argmax(1)[observed], minlength=C)
        want = np.eye(C)[votes.argmax()] if observed.any() else np.zeros(C)
        np.testing.assert_array_equal(got["majority"][b, i, j], want)
        np.testing.assert_allclose(got["majority_uniform"][b, i, j], want if observed.any() else np.full(C, 1 / C))
        np.testing.assert_allclose(got["average"][b, i, j], patch.mean(0), rtol=1e-6)
        soft = np.exp(patch.astype(np.float64))
        np.testing.assert_allclose(got["soft_max"][b, i, j], (soft / soft.sum(1, keepdims=True)).max(0), rtol=1e-5)
    assert not got["majority"][0, 0, 0].any()
    # with uniform rows for unobserved cells no row is zero, so every pair's logit m_i A m_j^T depends on A
    assert (got["majority_uniform"].sum(-1) > 0.99).all() and (got["soft_max"].sum(-1) > 0.99).all()
    np.testing.assert_array_equal(pool(fine, (8, 6), "majority").sum(-1), (fine.max(-1) - fine.min(-1) > 1e-4))
    with pytest.raises(ValueError, match="pooling mode"):
        pool_map(fine, (2, 3), "max")


def test_pool_labels_majority():
    labels = jnp.asarray([[[1, 1, 2, 3], [1, 0, 3, 3]]])
    np.testing.assert_array_equal(pool_labels(labels, (1, 2), 4), [[[1, 3]]])
    np.testing.assert_array_equal(pool_labels(labels, (2, 4), 4), labels)


def dense_z_se(p, y, m):
    b, h, w, d = y.shape
    a_obj = p["w1"] @ y.reshape(b, h * w, d) @ p["w2"]
    return jax.nn.relu(semantic_propagate_dense(m, a_obj, layer_norm_apply(p["ln"], y) @ p["theta"]))


def dense_z_sp(p, y, temperature=1.0):
    return jax.nn.relu(spatial_propagate_dense(layer_norm_apply(p["ln"], y) @ p["theta"], temperature))


def dense_layer(params, x, m, aggregation, temperature=1.0):
    """The Relationship Reasoning Layer written out with the N x N formulas."""
    if aggregation == "parallel":
        return x + dense_z_se(params["semantic"], x, m) + dense_z_sp(params["spatial"], x, temperature)
    y = x + dense_z_se(params["semantic"], x, m)
    return y + dense_z_sp(params["spatial"], y, temperature)


def released_dense_layer(params, x, m, aggregation):
    """The released code's AE.forward line by line (eval of its dropout: identity), N x N formulas,
    1x1 convs as channel products, batch norm from the batch's own mean and biased variance."""

    def conv_bn_relu(name, y):
        y = np.einsum("bhwc,cd->bhwd", y, params[name]["w"][0, 0])
        bn = params[f"{name}_bn"]
        return np.maximum((y - y.mean((0, 1, 2))) / np.sqrt(y.var((0, 1, 2)) + 1e-5) * bn["scale"] + bn["bias"], 0)

    t = conv_bn_relu("trans", np.asarray(x, np.float64))
    if aggregation == "parallel":
        se_y = dense_z_se(params["semantic"], t, m) + t
        sp_y = dense_z_sp(params["spatial"], t) + t
        y = se_y + sp_y
    else:
        y = dense_layer(params, t, m, aggregation)
    return conv_bn_relu("back", np.asarray(y, np.float64) + t), t


@pytest.mark.parametrize("aggregation,pooling", [("parallel", "majority"), ("sequential", "majority"),
                                                 ("parallel", "average"), ("parallel", "majority_uniform"),
                                                 ("parallel", "soft_max")])
def test_relationship_layer_equals_dense_formula(aggregation, pooling):
    h, w = 4, 6
    rng = np.random.default_rng(1)
    maps = rng.dirichlet(np.ones(C), size=(2, 2 * h, 2 * w)).astype(np.float32)
    maps[rng.uniform(size=maps.shape[:3]) < 0.5] = 1.0 / C   # unobserved cells,
    maps[0, :4, :4] = 1.0 / C                                 # some coarse cells with nothing observed
    maps = jnp.asarray(maps)
    x = jnp.asarray(rng.normal(size=(2, h, w, D)).astype(np.float32))
    layer = relationship_layer(True, True, aggregation, pooling, temperature=1.0)
    params, state = layer.init(jax.random.key(0), (h, w, D), maps.shape[1:])
    y, new_state, aux = jax.jit(lambda p, x, m: layer.apply(p, state, x, m, train=True))(params, x, maps)
    m = pool_map(maps, (h, w), pooling)
    np.testing.assert_allclose(y, dense_layer(params, x, m, aggregation), atol=1e-4)
    assert new_state == {} and aux["a_obj"].shape == (2, C, C)
    np.testing.assert_array_equal(aux["m"], m)


def belief_reference(maps, logits, out_hw, m_p):
    """M_p of a belief source by loops: each coarse cell keeps its majority-pooled row if one fine cell under
    it was observed, else takes one_hot(argmax logits) or softmax(logits) of its node."""
    m_in = np.asarray(pool_map(maps, out_hw, "majority"))
    out = m_in.copy()
    logits = np.asarray(logits, np.float64)
    for b, i, j in np.ndindex(*m_in.shape[:3]):
        if m_in[b, i, j].sum() == 0:
            z = logits[b, i, j]
            out[b, i, j] = np.eye(len(z))[np.argmax(z)] if m_p == "belief_hard" else np.exp(z - z.max()) / np.exp(z - z.max()).sum()
    return out


@pytest.mark.parametrize("m_p", ["belief_hard", "belief_soft", "belief_soft_stop"])
def test_belief_layer_equals_dense_formula_and_its_gradients(m_p):
    """The belief M_p (observed rows from the input, the class head's rows elsewhere) through the fast
    paths (class-pooled for hard rows, dense for soft) equals the N x N layer on the reference M_p; the head
    gets gradient from the propagation only with soft rows and no stop_gradient."""
    h, w = 4, 6
    rng = np.random.default_rng(2)
    maps = rng.dirichlet(np.ones(C), size=(2, 2 * h, 2 * w)).astype(np.float32)
    maps[rng.uniform(size=maps.shape[:3]) < 0.7] = 1.0 / C
    maps[0, :4, :4] = 1.0 / C
    maps = jnp.asarray(maps)
    x = jnp.asarray(rng.normal(size=(2, h, w, D)).astype(np.float32))
    layer = relationship_layer(True, True, "parallel", "majority", m_p=m_p)
    params, state = layer.init(jax.random.key(0), (h, w, D), maps.shape[1:])
    y, _, aux = jax.jit(lambda p, x, m: layer.apply(p, state, x, m, train=True))(params, x, maps)
    logits = class_head(params["semantic"]["belief"], x)
    m = belief_reference(maps, logits, (h, w), m_p)
    assert (np.asarray(pool_map(maps, (h, w), "majority")).sum(-1) == 0).sum() >= 4   # some nodes take the belief
    np.testing.assert_allclose(aux["m"], m, atol=1e-6)
    np.testing.assert_allclose(aux["belief"], logits, atol=1e-6)
    np.testing.assert_allclose(y, dense_layer(params, x, jnp.asarray(m, jnp.float32), "parallel"), atol=1e-4)
    head_grad = jax.grad(lambda p: jnp.sum(layer.apply(p, state, x, maps, train=True)[0] ** 2))(params)
    norm = float(jnp.linalg.norm(head_grad["semantic"]["belief"]["w"]))
    assert (norm > 0) == (m_p == "belief_soft"), norm


@pytest.mark.parametrize("block,one_label", [(16, False), (7, False), (16, True)])
def test_affinity_loss_equals_dense_with_gradients(block, one_label):
    """Context Prior's loss over query blocks (7 does not divide N = 24) equals the N x N formula, values and
    gradients; one label over the whole map (no negative pairs) keeps it finite."""
    rng = np.random.default_rng(3)
    q, k = (jnp.asarray(rng.normal(size=(2, 24, 5)).astype(np.float32)) for _ in range(2))
    labels = jnp.zeros((2, 4, 6), jnp.int32) if one_label else jnp.asarray(rng.integers(0, 4, (2, 4, 6)))
    fast = jax.value_and_grad(lambda q, k: affinity_loss(q, k, labels, 4, block), (0, 1))(q, k)
    dense = jax.value_and_grad(lambda q, k: affinity_loss_dense(q, k, labels, 4), (0, 1))(q, k)
    assert np.isfinite(float(fast[0]))
    np.testing.assert_allclose(fast[0], dense[0], rtol=1e-5)
    for g_fast, g_dense in zip(fast[1], dense[1]):
        np.testing.assert_allclose(g_fast, g_dense, rtol=1e-4, atol=1e-6)


def test_affinity_layer_equals_dense_formula():
    """SeGRM over the feature affinity: X + ReLU(softmax(q k^T) LN(X) Theta) + Z_sp, written out N x N."""
    h, w = 4, 6
    rng = np.random.default_rng(4)
    maps = jnp.asarray(rng.dirichlet(np.ones(C), size=(2, h, w)).astype(np.float32))
    x = jnp.asarray(rng.normal(size=(2, h, w, D)).astype(np.float32))
    layer = relationship_layer(True, True, "parallel", "majority", relation="affinity")
    params, state = layer.init(jax.random.key(0), (h, w, D), maps.shape[1:])
    y, _, aux = jax.jit(lambda p, x, m: layer.apply(p, state, x, m, train=True))(params, x, maps)
    p = params["semantic"]
    normed = layer_norm_apply(p["ln"], x).reshape(2, h * w, D)
    q, k = normed @ p["affinity"]["wq"], normed @ p["affinity"]["wk"]
    z_se = jax.nn.relu(jax.nn.softmax(q @ jnp.swapaxes(k, 1, 2), -1) @ (normed @ p["theta"])).reshape(x.shape)
    np.testing.assert_allclose(y, x + z_se + dense_z_sp(params["spatial"], x), atol=1e-4)
    np.testing.assert_allclose(aux["q"], q, atol=1e-5)
    assert aux["q"].shape == (2, h * w, C)


@pytest.mark.parametrize("aggregation", ["parallel", "sequential"])
def test_released_body_equals_the_authors_module(aggregation):
    h, w = 4, 4
    maps, _, x, _ = inputs(h, w, seed=7)
    maps = maps["uniform"]
    layer = relationship_layer(True, True, aggregation, "majority_uniform", body="released")
    params, state = layer.init(jax.random.key(2), (h, w, D), maps.shape[1:])
    rng = np.random.default_rng(3)  # batch-norm affine params away from (1, 0), so that they count
    for name in ("trans_bn", "back_bn"):
        params[name] = {"scale": jnp.asarray(rng.uniform(0.5, 1.5, D), jnp.float32),
                        "bias": jnp.asarray(rng.normal(0, 0.3, D), jnp.float32)}
    y, new_state, aux = jax.jit(lambda p, x, m: layer.apply(p, state, x, m, train=True))(params, x, maps)
    want, t = released_dense_layer(params, x, pool_map(maps, (h, w), "majority_uniform"), aggregation)
    np.testing.assert_allclose(y, want, atol=1e-4, rtol=1e-4)
    assert set(params) == {"semantic", "spatial", "trans", "trans_bn", "back", "back_bn"}
    assert params["trans"]["w"].shape == (1, 1, D, D) and set(new_state) == {"trans_bn", "back_bn"}
    trans = np.einsum("bhwc,cd->bhwd", x, params["trans"]["w"][0, 0])
    np.testing.assert_allclose(new_state["trans_bn"]["mean"], 0.1 * trans.mean((0, 1, 2)), atol=1e-5)
    assert aux["a_obj"].shape == (2, C, C)
    with pytest.raises(ValueError, match="body"):
        relationship_layer(body="theirs")


def test_relationship_layer_single_modules():
    h, w = 4, 4
    maps, _, x, _ = inputs(h, w, seed=5, b=1)
    maps = maps["soft"]
    spatial_only = relationship_layer(False, True)
    params, state = spatial_only.init(jax.random.key(0), (h, w, D), maps.shape[1:])
    y, _, aux = jax.jit(lambda p, x, m: spatial_only.apply(p, state, x, m, train=False))(params, x, maps)
    p = params["spatial"]
    want = x + jax.nn.relu(spatial_propagate_dense(layer_norm_apply(p["ln"], x) @ p["theta"]))
    np.testing.assert_allclose(y, want, atol=1e-5)
    assert set(params) == {"spatial"} and aux == {}
    with pytest.raises(ValueError):
        relationship_layer(False, False)


def test_knocked_out_module_leaves_the_other_branch_exactly():
    """rsmp knockout: zeroing a module's Theta removes its branch and nothing else (paper body)."""
    h, w = 4, 4
    maps, _, x, _ = inputs(h, w, seed=9, b=1)
    layer = relationship_layer(True, True)
    params, state = layer.init(jax.random.key(4), (h, w, D), maps["hard"].shape[1:])
    tree = {"hooks": {"up0": params, "layer1": params}, "head": {"w": jnp.ones(3)}}
    apply = jax.jit(lambda p, x, m: layer.apply(p, state, x, m, train=False)[0])
    no_se = knocked_out(tree, ["up0"], "semantic")
    p = params["spatial"]
    want = x + jax.nn.relu(spatial_propagate_dense(layer_norm_apply(p["ln"], x) @ p["theta"]))
    np.testing.assert_allclose(apply(no_se["hooks"]["up0"], x, maps["hard"]), want, atol=1e-5)
    both = knocked_out(no_se, ["up0"], "spatial")["hooks"]["up0"]
    np.testing.assert_array_equal(apply(both, x, maps["hard"]), x)
    assert no_se["hooks"]["layer1"] is params and np.all(params["semantic"]["theta"] != 0)   # others untouched
    names = [name for name, _, _ in knockout_settings(tree)]
    assert names == ["every module on", "SeGRM off at every block", "SpGRM off at every block",
                     "both off at every block", "SeGRM off at layer1", "SpGRM off at layer1",
                     "SeGRM off at up0", "SpGRM off at up0"]   # the network's order, not the dict's


@pytest.mark.parametrize("aggregation", ["parallel", "sequential"])
def test_gated_body_starts_as_the_identity_and_opens_to_the_paper_body(aggregation):
    """Gates at 0: the layer returns X exactly (and the gates get a gradient); gates at 1: the paper body."""
    h, w = 4, 4
    maps, _, x, _ = inputs(h, w, seed=11)
    maps = maps["soft"]
    gated, paper = (relationship_layer(True, True, aggregation, body=body) for body in ("gated", "paper"))
    params, state = gated.init(jax.random.key(1), (h, w, D), maps.shape[1:])
    run = lambda layer, p: layer.apply(p, state, x, maps, train=True)[0]
    np.testing.assert_array_equal(run(gated, params), x)
    grads = jax.grad(lambda p: jnp.sum(run(gated, p) ** 2))(params)["gates"]
    assert set(grads) == {"semantic", "spatial"} and all(float(jnp.abs(g).sum()) > 0 for g in grads.values())
    opened = {**params, "gates": jax.tree.map(jnp.ones_like, params["gates"])}
    body = {k: v for k, v in params.items() if k != "gates"}
    np.testing.assert_allclose(run(gated, opened), run(paper, body), atol=1e-6)
