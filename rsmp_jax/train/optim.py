"""Optimisers as (init, update) pairs over pytrees, in the shape of optax, written here.

    opt = adam(2e-4)                  # or adam(schedule): learning rate as a function of the update count
    opt_state = opt.init(params)
    updates, opt_state = opt.update(grads, opt_state, params)
    params = apply_updates(params, updates)

    opt = from_train_config(config["train"], steps_per_epoch)   # what `rsmp train` uses

A config's train section may set "beta1" (Adam's b1, default 0.9) and "lr_decay_per_epoch" (the
rate is multiplied by it after every epoch, PyTorch's ExponentialLR stepped once per epoch; default
1.0, a constant rate). The paper protocol uses the released code's values, 0.5 and 0.99
(jws39/semantic-map-prediction: train_options.py, pytorch_utils/base_trainer.py). SSCNav's recipe
(real-stanford/SSCNav train_cmplt.py, variant `sscnav_recipe`) adds "weight_decay" (PyTorch Adam's:
wd * param added to the gradient before the moments, every parameter; default 0) and "poly_power"
(the rate times (1 - count / total_steps) ** power over the whole run; default 0, no poly decay).

Each rule is written for one array and lifted to pytrees with `jax.tree.map`; a gradient tree whose
structure differs from the state's is an error, never a silent broadcast.
"""

from typing import Callable, NamedTuple, Union

import jax
import jax.numpy as jnp


class GradientTransformation(NamedTuple):
    init: Callable
    update: Callable


class AdamState(NamedTuple):
    count: jax.Array  # () int32, number of updates taken
    mu: object        # pytree like params: first-moment estimate
    nu: object        # pytree like params: second-moment estimate


def _check_same_structure(grads, reference, what: str) -> None:
    got, want = jax.tree.structure(grads), jax.tree.structure(reference)
    if got != want:
        raise ValueError(f"gradient tree does not match the {what}: got {got}, expected {want}")


TRAIN_DEFAULTS = {"beta1": 0.9, "lr_decay_per_epoch": 1.0, "weight_decay": 0.0, "poly_power": 0.0}


def epoch_decay(learning_rate: float, decay: float, steps_per_epoch: int) -> Callable:
    """count (updates taken before this one) -> learning_rate * decay ** (count // steps_per_epoch)."""

    def schedule(count):
        epoch = (count // steps_per_epoch).astype(jnp.float32)
        return learning_rate * jnp.power(jnp.float32(decay), epoch)

    return schedule


def poly_decay(learning_rate: float, total_steps: int, power: float) -> Callable:
    """count (updates taken before this one) -> learning_rate * (1 - count / total_steps) ** power,
    0 from total_steps on. SSCNav sets its rate after each update from the index of the batch just
    done, so there every rate comes one update later (its first two updates both use learning_rate)."""

    def schedule(count):
        left = jnp.clip(1.0 - count.astype(jnp.float32) / total_steps, 0.0, 1.0)
        return learning_rate * jnp.power(left, jnp.float32(power))

    return schedule


def adam(learning_rate: Union[float, Callable], b1: float = 0.9, b2: float = 0.999,
         eps: float = 1e-8, weight_decay: float = 0.0) -> GradientTransformation:
    """Adam (Kingma & Ba 2015, Algorithm 1) with bias correction; updates are to be added to params.
    learning_rate: a number, or a function of the number of updates taken before this one;
    weight_decay: PyTorch Adam's L2 term, g + weight_decay * param in place of g (needs params)."""
    rate = learning_rate if callable(learning_rate) else (lambda count: learning_rate)

    def init(params) -> AdamState:
        zeros = lambda p: jnp.zeros_like(p)
        return AdamState(jnp.zeros((), jnp.int32), jax.tree.map(zeros, params), jax.tree.map(zeros, params))

    def update(grads, state: AdamState, params=None):
        _check_same_structure(grads, state.mu, "optimizer state")
        if weight_decay:
            if params is None:
                raise ValueError("adam with weight_decay needs params in update")
            _check_same_structure(params, state.mu, "optimizer state")
            grads = jax.tree.map(lambda g, p: g + weight_decay * p, grads, params)
        count = state.count + 1
        mu = jax.tree.map(lambda m, g: b1 * m + (1 - b1) * g, state.mu, grads)
        nu = jax.tree.map(lambda v, g: b2 * v + (1 - b2) * jnp.square(g), state.nu, grads)
        t = count.astype(jnp.float32)
        mu_correction, nu_correction = 1 - b1 ** t, 1 - b2 ** t
        lr = rate(state.count)

        def step(m, v):
            return -lr * (m / mu_correction) / (jnp.sqrt(v / nu_correction) + eps)

        return jax.tree.map(step, mu, nu), AdamState(count, mu, nu)

    return GradientTransformation(init, update)


def product(*schedules: Callable) -> Callable:
    """count -> the product of the schedules' rates (each written for a base rate of 1)."""

    def schedule(count):
        rate = jnp.float32(1.0)
        for factor in schedules:
            rate = rate * factor(count)
        return rate

    return schedule


def from_train_config(train: dict, steps_per_epoch: int) -> GradientTransformation:
    """Adam of a config's train section: "learning_rate", optional "beta1", "lr_decay_per_epoch",
    "weight_decay" and "poly_power" (its total is train["epochs"] * steps_per_epoch); the decays multiply."""
    options = {**TRAIN_DEFAULTS, **{k: train[k] for k in TRAIN_DEFAULTS if k in train}}
    decays = []
    if options["lr_decay_per_epoch"] != 1.0:
        decays.append(epoch_decay(1.0, options["lr_decay_per_epoch"], steps_per_epoch))
    if options["poly_power"]:
        decays.append(poly_decay(1.0, train["epochs"] * steps_per_epoch, options["poly_power"]))
    base = train["learning_rate"]
    rate = (lambda count: base * product(*decays)(count)) if decays else base
    return adam(rate, b1=options["beta1"], weight_decay=options["weight_decay"])


def apply_updates(params, updates):
    """params + updates, leaf by leaf, keeping each leaf's dtype."""
    _check_same_structure(updates, params, "parameters")
    return jax.tree.map(lambda p, u: (p + u).astype(p.dtype), params, updates)
