"""The "No Prediction" baseline (Table 3): the accumulated partial map is the prediction.

logits = log(max(map, 1e-6)), so softmax(logits) is the input distribution (up to the floor) and
the predicted class of a cell is the argmax of its input. No parameters, no state, trainable False;
its loss is the per-pixel cross-entropy of those logits.
"""

import jax
import jax.numpy as jnp

from rsmp_jax.models.losses import pixel_cross_entropy
from rsmp_jax.models.model import Model, check_input_shape, check_maps

FLOOR = 1e-6


def build(config: dict) -> Model:
    name, classes = config["name"], config["num_classes"]

    def init(key, input_shape):
        del key
        check_input_shape(name, input_shape, classes)
        return {}, {}

    def apply(params, state, maps, *, train: bool):
        del params, train
        check_maps(name, maps, classes)
        return jnp.log(jnp.maximum(jax.lax.stop_gradient(maps), FLOOR)).astype(jnp.float32), state, {}

    def loss(params, state, batch, *, train: bool):
        logits, new_state, _ = apply(params, state, batch["map"], train=train)
        ce = pixel_cross_entropy(logits, batch["labels"])
        return ce, (new_state, {"ce": ce, "loss": ce})

    return Model(name, config, False, init, apply, loss)
