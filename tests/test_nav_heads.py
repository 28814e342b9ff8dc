"""The FC + softmax heads (Eqs. 3-5) on a separable toy set (rsmp_jax/nav/heads.py)."""

import jax
import numpy as np
import pytest

from rsmp_jax.nav import heads


@pytest.fixture(scope="module")
def toy():
    rng = np.random.default_rng(0)
    centres = rng.normal(size=(4, 32)) * 3.0
    y = rng.integers(0, 4, 400)
    x = np.abs(centres[y] + rng.normal(size=(400, 32))).astype(np.float32)  # non-negative, like ReLU6 features
    return x, y


def test_heads_learn_a_separable_toy_set(toy):
    x, y = toy
    relu_logits = True  # Eq. 3 as written
    cfg = dict(lr=3e-3, epochs=40, batch=64, relu_logits=relu_logits, weight_decay=1e-4)
    p0 = heads.init(jax.random.PRNGKey(0), x[:300], 4)
    before = heads.accuracy(p0, (x[300:], y[300:]), relu_logits)
    p, log = heads.fit(p0, jax.random.PRNGKey(1), (x[:300], y[:300]), (x[300:350], y[300:350]), cfg)
    assert before < 0.6
    assert heads.accuracy(p, (x[350:], y[350:]), relu_logits) == 1.0
    assert log[-1]["loss"] < log[0]["loss"]
    probs = np.asarray(heads.predict(p, x[:5], relu_logits))
    np.testing.assert_allclose(probs.sum(1), 1.0, rtol=1e-5)
    # Eq. 4: N_b * N_out + N_out trainable parameters
    assert sum(v.size for v in jax.tree.leaves(p["fc"])) == 32 * 4 + 4


def test_eq3_relu_and_eq5_softmax_against_numpy(toy):
    x, _ = toy
    p = heads.init(jax.random.PRNGKey(2), x, 4)
    z = (x[:3] - np.asarray(p["norm"]["mean"])) / np.asarray(p["norm"]["std"]) @ np.asarray(p["fc"]["w"]) + np.asarray(p["fc"]["b"])
    z = np.maximum(z, 0.0)
    want = np.exp(z) / np.exp(z).sum(1, keepdims=True)
    np.testing.assert_allclose(np.asarray(heads.predict(p, x[:3], True)), want, rtol=1e-5, atol=1e-6)
