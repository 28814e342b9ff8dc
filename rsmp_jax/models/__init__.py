"""Map predictors chosen by name: RSMPNet's ablation M0-M5 and the baselines of the paper's Table 3.

THE CONTRACT (rsmp_jax.train and rsmp_jax.eval code against it):

    rsmp_jax.models.build_model(config: dict) -> Model
        config: {"name": "m5", "width": 1.0, "lambda": 0.3, "num_classes": 27, ...}; an unknown
        name or an unknown key -> rsmp_jax.errors.UserError (one line, listing the valid ones).
    Model (a NamedTuple): name: str, config: dict, trainable: bool,
        init(key, input_shape=(H, W, C)) -> (params, state)      # state = batch-norm running stats
        apply(params, state, maps, *, train: bool) -> (logits (B,H,W,C) float32, new_state, aux: dict)
        loss(params, state, batch, *, train: bool) -> (scalar loss, (new_state, metrics: dict of scalars))
            batch: {"map": (B,H,W,27) float32 probabilities, "labels": (B,H,W) int32,
                    "observed": (B,H,W) bool}
            loss = lambda * CE + (1 - lambda) * L_A for variants with the semantic loss, plain
            per-pixel CE otherwise; metrics include "ce", "loss" and (where used) "relation_bce".
    Everything inside is jit-able (the trainer wraps loss in jax.value_and_grad + jit).

Config keys (all but "name" optional; `DEFAULTS` holds the defaults):
    name         one of VARIANTS: no_prediction, sscnav, l2m_unet (= m0), m0, m1, m2, m3, m4, m5
    width        channel multiplier of the ResNet-18 encoder and the decoder (1.0 = the paper's)
    lambda       lambda_M of Eq. 5, weight of the cross-entropy (0.3); used by m3, m4, m5
    num_classes  classes of the input and output maps (27)
    pooling      how M_p reaches each block's resolution: "majority" (default), "majority_uniform",
                 "average" or "soft_max" (the authors'; rsmp_jax.graph.pooling, docs/models.md)
    temperature  of the spatial adjacency -manhattan / T (1.0)
    block        key/row block of the blocked graph paths (None = automatic)
    body         the relationship layers' body: "paper" (X + Z_se + Z_sp, default) or "released" (the
                 authors' AE: 1x1 conv-BN-ReLU before and after the modules) or "gated" (the paper's with
                 each module's output gated per channel from 0); m1..m5 only
    m_p          where SeGRM's M_p comes from: "input" (default, the paper's), or the network's own class
                 belief at unobserved nodes: "belief_hard", "belief_soft", "belief_soft_stop"
                 (rsmp_jax.graph.belief; `majority` pooling only); m1, m3, m4, m5
    head_weight  weight of the class heads' mean cross-entropy beside the pixel CE (1.0); belief M_p, m0_heads

Variants (Table 1 and Table 3 of the paper):
    no_prediction  logits = log of the input map (its argmax is the prediction); no params, trainable False
    sscnav         SSCNav's completion network as its released code builds it: bottleneck blocks,
                   H/8 bottleneck, transposed-convolution decoder, CE ignoring void (models/sscnav.py)
    l2m_unet, m0   L2M's ResNetUNet (ResNet-18 encoder, lateral 1x1 convs, skips, full-res branch)
    m0_heads       m0 with a class head (and its CE) on every block, no propagation: the control of the
                   belief variants (beyond the paper)
    m1             m0 + SeGRM after every encoder and decoder block
    m2             m0 + SpGRM after every encoder and decoder block
    m3             m1 + semantic relationship loss (on the last SeGRM, at full resolution)
    m4             m0 + SeGRM then SpGRM (sequential) + semantic loss
    m5             m0 + SeGRM and SpGRM in parallel (X + Z_se + Z_sp) + semantic loss: RSMPNet

aux: for variants with SeGRM, {block: {"m": M_p at that block (B,h,w,C), "a_obj": (B,C,C)}} for
the blocks layer0..layer4, up3..up0, full; {} otherwise.
"""

from rsmp_jax.models.model import Model
from rsmp_jax.models.registry import DEFAULTS, VARIANTS, build_model

__all__ = ["Model", "build_model", "DEFAULTS", "VARIANTS"]
