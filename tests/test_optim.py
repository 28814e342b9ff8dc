import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rsmp_jax.train.optim import adam, apply_updates


def numpy_adam(params, grads_seq, lr, b1=0.9, b2=0.999, eps=1e-8):
    """Kingma & Ba, Algorithm 1, written out for one array."""
    m = np.zeros_like(params)
    v = np.zeros_like(params)
    p = params.copy()
    for t, g in enumerate(grads_seq, start=1):
        m = b1 * m + (1 - b1) * g
        v = b2 * v + (1 - b2) * g * g
        m_hat = m / (1 - b1 ** t)
        v_hat = v / (1 - b2 ** t)
        p = p - lr * m_hat / (np.sqrt(v_hat) + eps)
    return p


def test_adam_matches_numpy_reference_over_several_steps():
    rng = np.random.default_rng(0)
    w0 = rng.normal(size=(3, 4)).astype(np.float32)
    grads = [rng.normal(size=(3, 4)).astype(np.float32) for _ in range(7)]
    opt = adam(1e-2)
    params = {"layer": {"w": jnp.asarray(w0)}}
    state = opt.init(params)
    update = jax.jit(opt.update)
    for g in grads:
        updates, state = update({"layer": {"w": jnp.asarray(g)}}, state)
        params = apply_updates(params, updates)
    expected = numpy_adam(w0.astype(np.float64), [g.astype(np.float64) for g in grads], 1e-2)
    np.testing.assert_allclose(np.asarray(params["layer"]["w"]), expected, rtol=1e-5, atol=1e-6)
    assert int(state.count) == 7


def test_adam_rejects_mismatched_gradient_tree():
    opt = adam(1e-3)
    state = opt.init({"a": jnp.zeros(2)})
    with pytest.raises(ValueError, match="does not match"):
        opt.update({"b": jnp.zeros(2)}, state)
