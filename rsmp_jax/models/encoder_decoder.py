"""L2M's UNet (M0) and RSMPNet's M1-M5: ResNet-18 UNets with optional Relationship Reasoning
Layers. One builder; `rsmp_jax.models.registry` gives each variant its options (SeGRM, SpGRM,
aggregation, semantic loss).

The network is `rsmp_jax.nn.unet.resnet_unet`; with SeGRM or SpGRM, a relationship layer hooks
every encoder and decoder block (layer0..layer4, up3..up0, full). The semantic loss L_A uses the
last one ("full", at the map's resolution, so M_p is the hard input map and the labels are the
ground truth itself): loss = lambda CE + (1 - lambda) relation_bce.

Class heads (beyond the paper, issue 31): with a belief M_p (config `m_p`, rsmp_jax.graph.belief),
or as the control `class_heads=True` (the heads on every block of M0, no propagation), each block
has a class head whose cross-entropy against the block's pooled labels, averaged over the blocks
(head_ce), joins the pixel cross-entropy: CE + head_weight * head_ce in place of CE above.

Feature affinity (beyond the paper, issue 31): with relation "affinity" SeGRM propagates over
softmax(q k^T) of codes from the features (rsmp_jax.graph.affinity) at every block but `full`
(there the layer keeps SpGRM only) and L_A is Context Prior's affinity loss on the codes of `up0`
(H/2: its N^2 pairs are 1/16 of full resolution's; at `full` the loss alone cost 5.8x an M0 step at
width 0.5, benchmarks/bench_relation_variants.py); the control `affinity_head=True` is M0 with
those codes at `up0` and the same loss, lambda CE + (1 - lambda) L_A, but no propagation.
"""


import jax.numpy as jnp

from rsmp_jax.graph.pooling import HARD_ROWS, pool_labels
from rsmp_jax.graph.affinity import affinity_loss
from rsmp_jax.graph.belief import SOURCES, graph_rows
from rsmp_jax.graph.reasoning import affinity_head_hook, class_head_hook, relationship_layer
from rsmp_jax.graph.relation import relation_bce
from rsmp_jax.models.losses import pixel_cross_entropy, relationship_enhanced
from rsmp_jax.models.model import Model, check_input_shape, check_maps
from rsmp_jax.nn.unet import DECODER_BLOCKS, DOWNSAMPLING, resnet_unet

LOSS_BLOCK = DECODER_BLOCKS[-1]
AFFINITY_LOSS_BLOCK = DECODER_BLOCKS[-2]   # up0, at H/2


def build(config: dict, *, semantic: bool = False, spatial: bool = False,
          aggregation: str = "parallel", semantic_loss: bool = False, class_heads: bool = False,
          affinity_head: bool = False) -> Model:
    name, classes = config["name"], config["num_classes"]
    if semantic_loss and not semantic:
        raise ValueError(f"variant {name}: the semantic loss needs SeGRM")
    hooks = None
    if semantic or spatial:
        layer = relationship_layer(semantic, spatial, aggregation, config["pooling"],
                                   config["temperature"], config["block"], config["body"], config["m_p"],
                                   config["relation"])
        hooks = lambda block: layer
        if config["relation"] == "affinity":   # no affinity at full resolution: SpGRM alone there, if any
            last = relationship_layer(False, spatial, aggregation, temperature=config["temperature"],
                                      body=config["body"]) if spatial else None
            hooks = lambda block: last if block == LOSS_BLOCK else layer
    elif class_heads:
        head = class_head_hook()
        hooks = lambda block: head
    elif affinity_head:
        codes = affinity_head_hook()
        hooks = lambda block: codes if block == AFFINITY_LOSS_BLOCK else None
    net = resnet_unet(classes, config["width"], hooks=hooks)
    hard = graph_rows(config["m_p"]) if SOURCES[config["m_p"]] else HARD_ROWS[config["pooling"]]
    heads = class_heads or SOURCES[config["m_p"]] is not None
    affinity = affinity_head or (semantic and config["relation"] == "affinity")

    def init(key, input_shape):
        shape = check_input_shape(name, input_shape, classes, DOWNSAMPLING)
        _, params, state = net.init(key, shape)
        return params, state

    def apply(params, state, maps, *, train: bool):
        check_maps(name, maps, classes)
        logits, new_state, aux = net.apply(params, state, maps, train=train)
        return logits.astype("float32"), new_state, aux

    def loss(params, state, batch, *, train: bool):
        logits, new_state, aux = apply(params, state, batch["map"], train=train)
        ce = pixel_cross_entropy(logits, batch["labels"])
        metrics = {"ce": ce}
        total = ce
        if heads:
            head_ce = jnp.mean(jnp.stack([
                pixel_cross_entropy(out["belief"], pool_labels(batch["labels"], out["belief"].shape[1:3], classes))
                for out in aux.values() if "belief" in out]))
            metrics["head_ce"] = head_ce
            total = ce + config["head_weight"] * head_ce
        if semantic_loss or affinity_head:
            last = aux[AFFINITY_LOSS_BLOCK if affinity else LOSS_BLOCK]
            if affinity:
                labels = pool_labels(batch["labels"], (batch["labels"].shape[1] // 2, batch["labels"].shape[2] // 2),
                                     classes)
                l_a = metrics["affinity_loss"] = affinity_loss(last["q"], last["k"], labels, classes, config["block"])
            else:
                labels = pool_labels(batch["labels"], last["m"].shape[1:3], classes)
                l_a = metrics["relation_bce"] = relation_bce(last["m"], last["a_obj"], labels, config["block"], hard)
            total = relationship_enhanced(total, l_a, config["lambda"])
        metrics["loss"] = total
        return total, (new_state, metrics)

    return Model(name, config, True, init, apply, loss)
