"""Optimisers as (init, update) pairs over pytrees, in the shape of optax, written here.

    opt = adam(2e-4)
    opt_state = opt.init(params)
    updates, opt_state = opt.update(grads, opt_state, params)
    params = apply_updates(params, updates)

Each rule is written for one array and lifted to pytrees with `jax.tree.map`; a gradient tree whose
structure differs from the state's is an error, never a silent broadcast.
"""

from typing import Callable, NamedTuple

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


def adam(learning_rate: float, b1: float = 0.9, b2: float = 0.999, eps: float = 1e-8) -> GradientTransformation:
    """Adam (Kingma & Ba 2015, Algorithm 1) with bias correction; updates are to be added to params."""

    def init(params) -> AdamState:
        zeros = lambda p: jnp.zeros_like(p)
        return AdamState(jnp.zeros((), jnp.int32), jax.tree.map(zeros, params), jax.tree.map(zeros, params))

    def update(grads, state: AdamState, params=None):
        del params
        _check_same_structure(grads, state.mu, "optimizer state")
        count = state.count + 1
        mu = jax.tree.map(lambda m, g: b1 * m + (1 - b1) * g, state.mu, grads)
        nu = jax.tree.map(lambda v, g: b2 * v + (1 - b2) * jnp.square(g), state.nu, grads)
        t = count.astype(jnp.float32)
        mu_correction, nu_correction = 1 - b1 ** t, 1 - b2 ** t

        def step(m, v):
            return -learning_rate * (m / mu_correction) / (jnp.sqrt(v / nu_correction) + eps)

        return jax.tree.map(step, mu, nu), AdamState(count, mu, nu)

    return GradientTransformation(init, update)


def apply_updates(params, updates):
    """params + updates, leaf by leaf, keeping each leaf's dtype."""
    _check_same_structure(updates, params, "parameters")
    return jax.tree.map(lambda p, u: (p + u).astype(p.dtype), params, updates)
