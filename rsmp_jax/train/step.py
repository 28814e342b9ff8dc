"""The train state and the one jitted training step.

    train_state = init_train_state(model, optimizer, key, (H, W, C))
        = {"params": pytree, "state": pytree (batch-norm running statistics),
           "opt": optimizer state, "step": () int32 (updates taken)}
    step_fn = make_train_step(model, optimizer, mesh)
    train_state, metrics = step_fn(train_state, batch)   # train_state is donated

`model` follows the rsmp_jax.models contract: `model.init(key, input_shape) -> (params, state)` and
`model.loss(params, state, batch, train=True) -> (scalar, (new_state, metrics))`; the loss is the
model's (for RSMPNet L = lambda CE + (1 - lambda) L_A). `batch` = {"map": (B, H, W, C) float32,
"labels": (B, H, W) int32, "observed": (B, H, W) bool}. `metrics` is a dict of () float32: the
model's terms plus "loss", "grad_norm" and "param_norm" (global L2 norms), for the host to log and
check for finiteness.
"""

import jax
import jax.numpy as jnp

from rsmp_jax.train.optim import apply_updates
from rsmp_jax.train.sharding import batch_sharded, replicated


def init_train_state(model, optimizer, key, input_shape) -> dict:
    params, state = model.init(key, tuple(input_shape))
    return {"params": params, "state": state, "opt": optimizer.init(params), "step": jnp.zeros((), jnp.int32)}


def global_norm(tree) -> jax.Array:
    leaves = jax.tree.leaves(tree)
    return jnp.sqrt(sum(jnp.sum(jnp.square(x.astype(jnp.float32))) for x in leaves)) if leaves else jnp.zeros(())


def make_train_step(model, optimizer, mesh=None):
    """-> jitted (train_state, batch) -> (train_state, metrics); with `mesh`, batch sharded over it."""

    def step(train_state, batch):
        def loss_fn(params):
            return model.loss(params, train_state["state"], batch, train=True)

        (loss, (new_state, metrics)), grads = jax.value_and_grad(loss_fn, has_aux=True)(train_state["params"])
        updates, opt = optimizer.update(grads, train_state["opt"], train_state["params"])
        params = apply_updates(train_state["params"], updates)
        metrics = {**metrics, "loss": loss, "grad_norm": global_norm(grads), "param_norm": global_norm(params)}
        new = {"params": params, "state": new_state, "opt": opt, "step": train_state["step"] + 1}
        return new, jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), metrics)

    if mesh is None:
        return jax.jit(step, donate_argnums=0)
    return jax.jit(step, donate_argnums=0, in_shardings=(replicated(mesh), batch_sharded(mesh)),
                   out_shardings=(replicated(mesh), replicated(mesh)))
