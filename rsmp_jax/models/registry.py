"""Variants by name: a lookup table from name to (builder, options), never a chain of ifs.

`build_model(config)` fills `DEFAULTS`, validates every key and value (UserError naming the key
and listing the valid choices) and calls the variant's builder with its options.
"""

from typing import Callable, NamedTuple

from rsmp_jax.classes import NUM_CLASSES, VOID
from rsmp_jax.errors import UserError
from rsmp_jax.graph.belief import SOURCES
from rsmp_jax.graph.pooling import MODES
from rsmp_jax.graph.reasoning import BODIES, RELATIONS
from rsmp_jax.models import encoder_decoder, no_prediction, sscnav
from rsmp_jax.models.model import Model


class Variant(NamedTuple):
    build: Callable   # (config, **options) -> Model
    options: dict


VARIANTS = {
    "no_prediction": Variant(no_prediction.build, {}),
    # SSCNav's loss ignores its "unknown" channel; ours is void (rsmp_jax.models.sscnav)
    "sscnav": Variant(sscnav.build, {"ignore_label": VOID}),
    "l2m_unet": Variant(encoder_decoder.build, {}),
    "m0": Variant(encoder_decoder.build, {}),
    # the control of the belief variants (issue 31): M0 with a class head and its loss on every block, no propagation
    "m0_heads": Variant(encoder_decoder.build, {"class_heads": True}),
    # the control of the feature affinity (issue 31): M0 with the affinity codes and loss at `full`, no propagation
    "m0_affinity": Variant(encoder_decoder.build, {"affinity_head": True}),
    "m1": Variant(encoder_decoder.build, {"semantic": True}),
    "m2": Variant(encoder_decoder.build, {"spatial": True}),
    "m3": Variant(encoder_decoder.build, {"semantic": True, "semantic_loss": True}),
    "m4": Variant(encoder_decoder.build, {"semantic": True, "spatial": True,
                                          "aggregation": "sequential", "semantic_loss": True}),
    "m5": Variant(encoder_decoder.build, {"semantic": True, "spatial": True,
                                          "aggregation": "parallel", "semantic_loss": True}),
}

DEFAULTS = {"width": 1.0, "lambda": 0.3, "num_classes": NUM_CLASSES, "pooling": "majority",
            "temperature": 1.0, "block": None, "body": "paper", "residual_bn_init": "one",
            "input_encoding": "probabilities", "loss_void": "ignored", "m_p": "input", "head_weight": 1.0, "relation": "class"}

# keys that only some variants read: any other variant must leave them at their default
ONLY_FOR = {"residual_bn_init": ("sscnav",), "input_encoding": ("sscnav",), "loss_void": ("sscnav",), "body": ("m1", "m2", "m3", "m4", "m5"),
            "m_p": ("m1", "m3", "m4", "m5"), "relation": ("m1", "m3", "m4", "m5"),
            "head_weight": ("m0_heads", "m1", "m3", "m4", "m5")}

# key -> (predicate on the value, what a valid value is)
_CHECKS = {
    "width": (lambda v: isinstance(v, (int, float)) and v > 0, "a number > 0"),
    "lambda": (lambda v: isinstance(v, (int, float)) and 0 <= v <= 1, "a number in [0, 1]"),
    "num_classes": (lambda v: isinstance(v, int) and v >= 2, "an integer >= 2"),
    "pooling": (lambda v: v in MODES, f"one of {', '.join(MODES)}"),
    "temperature": (lambda v: isinstance(v, (int, float)) and v > 0, "a number > 0"),
    "block": (lambda v: v is None or (isinstance(v, int) and v >= 1), "None or an integer >= 1"),
    "body": (lambda v: v in BODIES, f"one of {', '.join(BODIES)}"),
    "residual_bn_init": (lambda v: v in sscnav.RESIDUAL_BN_INITS, f"one of {', '.join(sscnav.RESIDUAL_BN_INITS)}"),
    "input_encoding": (lambda v: v in sscnav.INPUT_ENCODINGS, f"one of {', '.join(sscnav.INPUT_ENCODINGS)}"),
    "loss_void": (lambda v: v in sscnav.LOSS_VOID, f"one of {', '.join(sscnav.LOSS_VOID)}"),
    "m_p": (lambda v: v in SOURCES, f"one of {', '.join(SOURCES)}"),
    "relation": (lambda v: v in RELATIONS, f"one of {', '.join(RELATIONS)}"),
    "head_weight": (lambda v: isinstance(v, (int, float)) and v >= 0, "a number >= 0"),
}


def build_model(config: dict) -> Model:
    if not isinstance(config, dict) or "name" not in config:
        raise UserError(f"model config: needs a 'name', one of {', '.join(VARIANTS)}")
    name = config["name"]
    if name not in VARIANTS:
        raise UserError(f"model config: unknown name {name!r}; valid names: {', '.join(VARIANTS)}")
    unknown = sorted(set(config) - set(DEFAULTS) - {"name"})
    if unknown:
        raise UserError(f"model config: unknown key(s) {', '.join(map(repr, unknown))}; "
                        f"valid keys: name, {', '.join(DEFAULTS)}")
    full = {"name": name, **DEFAULTS, **{k: v for k, v in config.items() if k != "name"}}
    for key, (valid, what) in _CHECKS.items():
        if isinstance(full[key], bool) or not valid(full[key]):
            raise UserError(f"model config: {key}={full[key]!r}: expected {what}")
    for key, names in ONLY_FOR.items():
        if name not in names and full[key] != DEFAULTS[key]:
            raise UserError(f"model config: {key}={full[key]!r} applies only to {', '.join(names)}, not {name}")
    if SOURCES[full["m_p"]] is not None and full["pooling"] != "majority":
        raise UserError(f"model config: m_p={full['m_p']!r} needs pooling='majority', not {full['pooling']!r}")
    if SOURCES[full["m_p"]] is not None and full["relation"] != "class":
        raise UserError(f"model config: m_p={full['m_p']!r} needs relation='class', not {full['relation']!r}")
    variant = VARIANTS[name]
    return variant.build(full, **variant.options)
