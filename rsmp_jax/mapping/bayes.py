"""Bayesian accumulation of registered class distributions: p <- normalise(p * p_obs).

Works in log space and renormalises every step (a logsumexp), so long episodes neither
underflow nor overflow; probabilities are clamped at `TINY` before the log, so a zero in an
observation down-weights a class by ~1e-30 instead of producing -inf or NaN.

- `bayes_update(log_acc, grid)`: log_acc (..., C) normalised log-probabilities, grid (..., C)
  probabilities of one observation -> the normalised log posterior (..., C).
- `bayes_accumulate(grids)`: grids (B, T, H, W, C) of step grids already registered into one
  frame -> (B, T, H, W, C) float32 probabilities: entry t is the normalised product of steps
  0..t, starting from uniform. lax.scan over time, vmap over episodes, jit.
"""

import jax
import jax.numpy as jnp

TINY = 1e-30


def uniform_log(shape: tuple) -> jnp.ndarray:
    """Log of the uniform distribution over the last axis of `shape`."""
    return jnp.full(shape, -jnp.log(shape[-1]), jnp.float32)


def bayes_update(log_acc: jnp.ndarray, grid: jnp.ndarray) -> jnp.ndarray:
    log_post = log_acc + jnp.log(jnp.maximum(grid.astype(jnp.float32), TINY))
    return log_post - jax.nn.logsumexp(log_post, axis=-1, keepdims=True)


def _accumulate_one(grids: jnp.ndarray) -> jnp.ndarray:
    def step(log_acc, grid):
        log_acc = bayes_update(log_acc, grid)
        return log_acc, jnp.exp(log_acc)

    return jax.lax.scan(step, uniform_log(grids.shape[1:]), grids)[1]


bayes_accumulate = jax.jit(jax.vmap(_accumulate_one))
