"""Map predictors for the agent: one trained model, or an ensemble of them vmapped over members.

`load_predictor(sources, map_shape)`: sources a list of run directories or shipped-model folders
(None = the model shipped in the package), all of one architecture (the same config "model" section)
-> (titles, predict), predict from `ensemble_predictor(model, params, states)`:
predict(ego (H, W, C) probabilities) -> (mean (H, W, C), std (H, W, C)) float32 numpy: the members'
softmax probabilities, their mean and standard deviation over members (0 for one member). The
members' params and batch-norm statistics are stacked on a leading axis and the eval-mode apply is
vmapped over it and jit-compiled once (tests/test_objectnav_ensemble.py checks it against each
member applied alone).
"""

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.eval.shipped import load_model


def stack_members(trees: list):
    return jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *trees)


def ensemble_predictor(model, params: list, states: list):
    """The members' (params, batch-norm state) of one `model` -> predict(ego (H, W, C)) -> (mean, std)
    (H, W, C) float32 numpy of their softmax probabilities (ego normalised to sum 1 per cell first);
    the members are stacked and the eval-mode apply vmapped over them, jit-compiled once."""
    params, states = stack_members(params), stack_members(states)

    def member(p, s, ego):
        return jax.nn.softmax(model.apply(p, s, ego[None], train=False)[0][0], axis=-1)

    @jax.jit
    def apply(ego):
        probs = jax.vmap(member, in_axes=(0, 0, None))(params, states, ego)
        return probs.mean(axis=0), probs.std(axis=0)

    def predict(ego):
        ego = jnp.asarray(ego, jnp.float32)
        mean, std = apply(ego / ego.sum(axis=-1, keepdims=True))
        return np.asarray(mean), np.asarray(std)

    return predict


def load_predictor(sources: list, map_shape: tuple) -> tuple:
    loaded = [load_model(source) for source in sources]
    if not loaded:
        raise UserError("a model row needs at least one model (run directory or 'shipped')")
    first = loaded[0][0]
    for source, (config, *_rest) in zip(sources, loaded):
        if config["model"] != first["model"]:
            raise UserError(f"{source}: model {config['model']} differs from the first member's {first['model']}; "
                            "an ensemble's members must share one architecture")
        if tuple(config["data"]["map_shape"]) != tuple(map_shape):
            raise UserError(f"{source}: the model takes maps {config['data']['map_shape']}, the agent makes "
                            f"{list(map_shape)}")
    predict = ensemble_predictor(loaded[0][1], [p for _, _, p, _, _ in loaded], [s for _, _, _, s, _ in loaded])
    titles = [("shipped" if s is None else str(s)) + f" ({c['name']}, seed {c['train']['seed']})"
              for s, (c, *_r) in zip(sources, loaded)]
    return titles, predict
