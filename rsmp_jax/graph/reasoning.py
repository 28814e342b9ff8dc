"""SeGRM, SpGRM and the Relationship Reasoning Layer (Sec. 3.2), as UNet block hooks.

At a block with features X (B, h, w, D) (N = h w nodes) and the network input M (B, H, W, C),
M_p = pool_map(M, (h, w), pooling) and, per module, the GCN step of Eq. 1 with the row-softmax
normalisation of Guan et al.: Z = ReLU(softmax_rows(A) . LN(X) . Theta).

- SeGRM: A_obj = W1 X W2 (B, C, C) (Eq. 2; W1 (C, N) maps nodes to classes, W2 (D, C) channels to
  classes), A = M_p A_obj M_p^T (Eq. 3), propagated by `semantic_propagate`.
  params {"w1", "w2", "ln": {"scale", "bias"}, "theta" (D, D)}.
- SpGRM: A = -manhattan / temperature (Eq. 4), propagated by `spatial_propagate`.
  params {"ln", "theta"}.
- The layer: "parallel" (the paper's): X + Z_se(X) + Z_sp(X); "sequential" (Guan et al.'s):
  Y = X + Z_se(X), then Y + Z_sp(Y); with one module only, X + Z.
- Its body (`body`): "paper" is the above on X itself (Eq. 1 and Fig. 2 (d) of the paper).
  "released" is the RSMPNet authors' `AE` module (jws39/semantic-map-prediction,
  models/networks/resnetUnet.py): T = ReLU(BN(conv1x1(X))) first, the modules on T, the
  residual branches summed as theirs are ((Z_se(T) + T) + (Z_sp(T) + T) in parallel, the layer
  above on T otherwise), then + T, and the output ReLU(BN(conv1x1(.))), which replaces X. Both
  1x1 convolutions keep D channels and have no bias (as theirs); their dropout (0.1, twice) is
  left out (our hooks take no random key; docs/models.md). Extra params {"trans", "back"} (conv
  {"w"}), {"trans_bn", "back_bn"} (BN {"scale", "bias"}); state: the two BNs' running statistics.
  "gated" (beyond the paper) is "paper" with each module's output scaled per channel by a gate
  that starts at 0: X + g_se * Z_se + g_sp * Z_sp; params["gates"] {"semantic", "spatial"} (D,).

- SeGRM's adjacency (`relation`, beyond the paper): "class" (the paper's M_p A_obj M_p^T) or
  "affinity" (Context Prior's form, `rsmp_jax.graph.affinity`: softmax_rows(q k^T) with q, k =
  LN(X) W_q, LN(X) W_k of rank C; params["semantic"] {"ln", "theta", "affinity": {"wq", "wk"}}; aux
  {"q", "k"} (B, N, C) for its loss). `affinity_head_hook()` is its codes alone (no propagation).
- M_p (`m_p`, beyond the paper, `rsmp_jax.graph.belief`): "input" (the paper's: the pooled input map)
  or the network's own class belief where a node is unobserved ("belief_hard", "belief_soft",
  "belief_soft_stop"; `majority` pooling only); the class head is params["semantic"]["belief"].

`relationship_layer(...)` returns a `rsmp_jax.nn.layers.BlockHook`; its aux holds, when SeGRM is
present, {"m": M_p (B, h, w, C), "a_obj": A_obj (B, C, C)}: what the relationship loss needs, and
with a belief M_p "belief": the class head's logits (B, h, w, C). `class_head_hook()` is the class
head alone (x unchanged, aux {"belief": logits}): the control that has the heads and their loss
without any propagation.
The "paper" and "gated" bodies keep no state ({}). M_p of a pooling mode with hard rows (HARD_ROWS: "majority",
"majority_uniform") selects the exact class-pooled propagation; the others the dense / blocked one.
"""

import math

import jax
import jax.numpy as jnp

from rsmp_jax.graph.affinity import affinity_codes, affinity_init
from rsmp_jax.graph.belief import SOURCES, belief_map, class_head, class_head_init, graph_rows
from rsmp_jax.graph.pooling import HARD_ROWS, pool_map
from rsmp_jax.graph.propagate import attention, semantic_propagate, spatial_propagate
from rsmp_jax.nn import init as initializers
from rsmp_jax.nn.layers import BlockHook, conv2d, matmul_last
from rsmp_jax.nn.norm import batch_norm, layer_norm, layer_norm_apply

AGGREGATIONS = ("parallel", "sequential")
RELATIONS = ("class", "affinity")
# "gated" (beyond the paper, issue 31): the paper's body with a zero-initialised gate per channel on
# each module's output, X + g_se * Z_se + g_sp * Z_sp (SkipInit / ReZero), so that the layer, and M5,
# start as the identity, and M0, and each module enters only as far as training opens its gate
BODIES = ("paper", "released", "gated")
_theta_init = initializers.glorot_uniform()


def _gcn_init(key, d):
    _, ln = layer_norm().init(None, (d,))
    return {"ln": ln, "theta": _theta_init(key, (d, d))}


def _gcn_values(params, x):
    """LN(X) . Theta, the values every propagation step mixes."""
    return matmul_last(layer_norm_apply(params["ln"], x), params["theta"])


def segrm_init(key, feature_shape, num_classes: int):
    h, w, d = feature_shape
    k1, k2, k3 = jax.random.split(key, 3)
    return {**_gcn_init(k3, d),
            "w1": initializers.normal(1 / math.sqrt(h * w))(k1, (num_classes, h * w)),
            "w2": initializers.normal(1 / math.sqrt(d))(k2, (d, num_classes))}


def segrm(params, x, m, *, block=None, hard=None):
    """x (B, h, w, D), m (B, h, w, C) -> (Z_se (B, h, w, D), A_obj (B, C, C))."""
    b, h, w, d = x.shape
    a_obj = params["w1"] @ x.reshape(b, h * w, d) @ params["w2"]
    z = semantic_propagate(m, a_obj, _gcn_values(params, x), block=block, hard=hard)
    return jax.nn.relu(z), a_obj


def affinity_segrm_init(key, feature_shape, num_classes: int):
    k_gcn, k_codes = jax.random.split(key)
    return {**_gcn_init(k_gcn, feature_shape[-1]), "affinity": affinity_init(k_codes, feature_shape[-1], num_classes)}


def affinity_segrm(params, x, *, block=None):
    """x (B, h, w, D) -> (Z (B, h, w, D), {"q", "k"} (B, N, C)): softmax_rows(q k^T) . LN(X) Theta."""
    normed = layer_norm_apply(params["ln"], x)
    q, k = affinity_codes(params["affinity"], normed)
    values = matmul_last(normed, params["theta"])
    z = attention(q, k, values.reshape(x.shape[0], -1, x.shape[-1]), block).reshape(x.shape)
    return jax.nn.relu(z), {"q": q, "k": k}


def spgrm_init(key, feature_shape):
    return _gcn_init(key, feature_shape[-1])


def spgrm(params, x, *, temperature=1.0):
    """x (B, h, w, D) -> Z_sp (B, h, w, D)."""
    return jax.nn.relu(spatial_propagate(_gcn_values(params, x), temperature))


def _pointwise(d):
    """The released body's 1x1 convolution, D -> D channels, no bias (PyTorch's default init)."""
    return conv2d(d, 1, 1, 0, bias=False)


def relationship_layer(semantic: bool = True, spatial: bool = True, aggregation: str = "parallel",
                       pooling: str = "majority", temperature: float = 1.0, block=None,
                       body: str = "paper", m_p: str = "input", relation: str = "class") -> BlockHook:
    if not (semantic or spatial):
        raise ValueError("relationship_layer: needs SeGRM, SpGRM or both")
    if aggregation not in AGGREGATIONS:
        raise ValueError(f"relationship_layer: aggregation {aggregation!r}, expected one of {AGGREGATIONS}")
    if body not in BODIES:
        raise ValueError(f"relationship_layer: body {body!r}, expected one of {BODIES}")
    if m_p not in SOURCES:
        raise ValueError(f"relationship_layer: m_p {m_p!r}, expected one of {tuple(SOURCES)}")
    if relation not in RELATIONS:
        raise ValueError(f"relationship_layer: relation {relation!r}, expected one of {RELATIONS}")
    belief = SOURCES[m_p] is not None
    if belief and relation != "class":
        raise ValueError("relationship_layer: a belief M_p needs relation 'class'")
    if belief and not (semantic and pooling == "majority"):
        raise ValueError(f"relationship_layer: m_p {m_p!r} needs SeGRM and majority pooling")
    hard = graph_rows(m_p) if belief else HARD_ROWS[pooling]
    bn = batch_norm()

    def init(key, feature_shape, input_shape):
        k_se, k_sp, k_trans, k_back, k_head = jax.random.split(key, 5)
        params, state = {}, {}
        if semantic and relation == "affinity":
            params["semantic"] = affinity_segrm_init(k_se, feature_shape, input_shape[-1])
        elif semantic:
            params["semantic"] = segrm_init(k_se, feature_shape, input_shape[-1])
            if belief:
                params["semantic"]["belief"] = class_head_init(k_head, feature_shape[-1], input_shape[-1])
        if spatial:
            params["spatial"] = spgrm_init(k_sp, feature_shape)
        if body == "gated":
            params["gates"] = {name: jnp.zeros(feature_shape[-1], jnp.float32)
                               for name, on in (("semantic", semantic), ("spatial", spatial)) if on}
        if body == "released":
            for name, k in (("trans", k_trans), ("back", k_back)):
                _, params[name] = _pointwise(feature_shape[-1]).init(k, feature_shape)
                _, params[f"{name}_bn"], state[f"{name}_bn"] = bn.init(None, feature_shape)
        return params, state

    def conv_bn_relu(params, state, name, x, train):
        """ReLU(BN(conv1x1(x))) with params[name], params[name + "_bn"] -> (y, new BN statistics)."""
        y, stats = bn.apply(params[f"{name}_bn"], state[f"{name}_bn"], _pointwise(x.shape[-1]).apply(params[name], x),
                            train=train)
        return jax.nn.relu(y), stats

    def gated(params, name, z):
        return z * params["gates"][name].astype(z.dtype) if body == "gated" else z

    def modules(params, x, inputs):
        """The paper's layer on x -> (y, aux)."""
        aux, y = {}, x
        if semantic and relation == "affinity":
            z_se, aux = affinity_segrm(params["semantic"], x, block=block)
            y = y + gated(params, "semantic", z_se)
        elif semantic:
            m = pool_map(inputs, x.shape[1:3], pooling)
            if belief:
                logits = class_head(params["semantic"]["belief"], x)
                m = belief_map(m, logits, m_p)
                aux["belief"] = logits
            z_se, a_obj = segrm(params["semantic"], x, m, block=block, hard=hard)
            aux.update(m=m, a_obj=a_obj)
            y = y + gated(params, "semantic", z_se)
        if spatial:
            source = y if aggregation == "sequential" else x
            y = y + gated(params, "spatial", spgrm(params["spatial"], source, temperature=temperature))
        return y, aux

    def apply(params, state, x, inputs, *, train: bool):
        if body != "released":
            y, aux = modules(params, x, inputs)
            return y, state, aux
        t, trans_stats = conv_bn_relu(params, state, "trans", x, train)
        y, aux = modules(params, t, inputs)
        if semantic and spatial and aggregation == "parallel":
            y = y + t            # theirs: (Z_se(T) + T) + (Z_sp(T) + T)
        out, back_stats = conv_bn_relu(params, state, "back", y + t, train)
        return out, {"trans_bn": trans_stats, "back_bn": back_stats}, aux

    return BlockHook(init, apply)


def class_head_hook() -> BlockHook:
    """The belief variants' class head alone, with no propagation (the control row `m0_heads`)."""

    def init(key, feature_shape, input_shape):
        return {"belief": class_head_init(key, feature_shape[-1], input_shape[-1])}, {}

    def apply(params, state, x, inputs, *, train: bool):
        return x, state, {"belief": class_head(params["belief"], x)}

    return BlockHook(init, apply)


def affinity_head_hook() -> BlockHook:
    """The feature affinity's codes alone, with no propagation (the control row `m0_affinity`): aux
    {"q", "k"} from LN(X) of the block it hooks."""

    def init(key, feature_shape, input_shape):
        _, ln = layer_norm().init(None, feature_shape[-1:])
        return {"ln": ln, "affinity": affinity_init(key, feature_shape[-1], input_shape[-1])}, {}

    def apply(params, state, x, inputs, *, train: bool):
        q, k = affinity_codes(params["affinity"], layer_norm_apply(params["ln"], x))
        return x, state, {"q": q, "k": k}

    return BlockHook(init, apply)
