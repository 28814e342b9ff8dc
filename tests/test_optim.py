import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rsmp_jax.errors import UserError
from rsmp_jax.train.config import check_config, load_config
from rsmp_jax.train.optim import adam, apply_updates, epoch_decay, from_train_config, poly_decay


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


def test_epoch_decay_schedule_and_beta1_match_numpy_reference():
    """The paper protocol's optimiser (beta1 0.5, rate x0.99 per epoch) as a config: 3 steps per
    epoch, 7 steps, so the rate is lr, lr, lr, 0.99 lr, ..., 0.99^2 lr."""
    rng = np.random.default_rng(1)
    w0 = rng.normal(size=(5,)).astype(np.float32)
    grads = [rng.normal(size=(5,)).astype(np.float32) for _ in range(7)]
    opt = from_train_config({"learning_rate": 1e-2, "beta1": 0.5, "lr_decay_per_epoch": 0.99}, steps_per_epoch=3)
    schedule = epoch_decay(1e-2, 0.99, 3)
    np.testing.assert_allclose([float(schedule(jnp.int32(t))) for t in range(7)],
                               [1e-2 * 0.99 ** (t // 3) for t in range(7)], rtol=1e-6)
    params, state = jnp.asarray(w0), opt.init(jnp.asarray(w0))
    for g in grads:
        updates, state = opt.update(jnp.asarray(g), state)
        params = apply_updates(params, updates)
    # numpy: Adam with b1 = 0.5, one step at a time with that step's rate
    m, v, p = np.zeros(5), np.zeros(5), w0.astype(np.float64)
    for t, g in enumerate(grads, start=1):
        m, v = 0.5 * m + 0.5 * g, 0.999 * v + 0.001 * g * g
        p = p - 1e-2 * 0.99 ** ((t - 1) // 3) * (m / (1 - 0.5 ** t)) / (np.sqrt(v / (1 - 0.999 ** t)) + 1e-8)
    np.testing.assert_allclose(np.asarray(params), p, rtol=1e-5, atol=1e-6)


def test_train_config_without_the_optional_keys_is_todays_adam():
    rng = np.random.default_rng(2)
    w0, g = jnp.asarray(rng.normal(size=(4,)), jnp.float32), jnp.asarray(rng.normal(size=(4,)), jnp.float32)
    a, b = from_train_config({"learning_rate": 3e-3}, steps_per_epoch=1), adam(3e-3)
    sa, sb = a.init(w0), b.init(w0)
    for _ in range(3):  # several epochs: a decay would show
        (ua, sa), (ub, sb) = a.update(g, sa), b.update(g, sb)
        np.testing.assert_array_equal(np.asarray(ua), np.asarray(ub))


@pytest.mark.parametrize("train,message", [
    ({"beta1": 1.0}, r"'train.beta1' must be a number in \[0, 1\)"),
    ({"lr_decay_per_epoch": 0}, r"'train.lr_decay_per_epoch' must be a number in \(0, 1\]"),
    ({"lr_decay": 0.99}, "unknown config key 'train.lr_decay'"),
    ({"weight_decay": -1e-6}, r"'train.weight_decay' must be a number in \[0, 1\)"),
    ({"poly_power": "0.9"}, r"'train.poly_power' must be a number in \[0, 10\]"),
])
def test_optional_train_keys_are_checked(train, message):
    config = load_config("experiments/cpu.py:m0")
    config["train"].update(train)
    with pytest.raises(UserError, match=message):
        check_config(config, "x.py:m0")


def test_paper_protocol_has_the_released_optimiser_and_the_others_do_not():
    paper, cpu, smoke = (load_config(f"experiments/{p}.py:m5")["train"] for p in ("paper", "cpu", "smoke"))
    assert paper["beta1"] == 0.5 and paper["lr_decay_per_epoch"] == 0.99
    assert not {"beta1", "lr_decay_per_epoch"} & (set(cpu) | set(smoke))
    assert not {"weight_decay", "poly_power"} & (set(cpu) | set(smoke) | set(paper))


@pytest.mark.parametrize("protocol,variant,base", [("cpu", "sscnav_recipe", "sscnav"), ("paper", "sscnav_recipe", "sscnav"),
                                                   ("cpu", "sscnav_recipe_zero_init", "sscnav_zero_init"),
                                                   ("cpu", "sscnav_recipe_zero_init_void", "sscnav_zero_init")])
def test_sscnav_recipe_has_sscnavs_optimiser_and_the_protocols_epochs(protocol, variant, base):
    """SSCNav's train_cmplt.py / config.json: Adam lr 1e-3, weight decay 1e-6, poly 0.9, batch 4; none
    of the protocol's own optimiser keys (the paper protocol's beta1 0.5 and per-epoch decay)."""
    recipe = load_config(f"experiments/{protocol}.py:{variant}")
    base = load_config(f"experiments/{protocol}.py:{base}")
    assert {k: recipe["train"][k] for k in ("batch_size", "learning_rate", "weight_decay", "poly_power")} == {
        "batch_size": 4, "learning_rate": 1e-3, "weight_decay": 1e-6, "poly_power": 0.9}
    assert not {"beta1", "lr_decay_per_epoch"} & set(recipe["train"])
    assert recipe["train"]["epochs"] == base["train"]["epochs"]
    void = {"loss_void": "counted"} if variant.endswith("_void") else {}
    assert recipe["model"] == {**base["model"], "input_encoding": "one_hot_unknown", **void}


def test_poly_decay_and_pytorch_weight_decay_match_numpy_reference():
    """SSCNav's optimiser as a config (Adam lr 1e-2, weight_decay 0.1 as PyTorch applies it: g + wd p
    before the moments; rate lr (1 - t / T) ** 0.9 with T = epochs * steps_per_epoch = 6), 6 steps."""
    rng = np.random.default_rng(3)
    w0 = rng.normal(size=(5,)).astype(np.float32)
    grads = [rng.normal(size=(5,)).astype(np.float32) for _ in range(6)]
    train = {"learning_rate": 1e-2, "weight_decay": 0.1, "poly_power": 0.9, "epochs": 2}
    opt = from_train_config(train, steps_per_epoch=3)
    np.testing.assert_allclose([float(poly_decay(1e-2, 6, 0.9)(jnp.int32(t))) for t in range(8)],
                               [1e-2 * max(0.0, 1 - t / 6) ** 0.9 for t in range(8)], rtol=1e-6, atol=1e-12)
    params, state = jnp.asarray(w0), opt.init(jnp.asarray(w0))
    update = jax.jit(opt.update)
    for g in grads:
        updates, state = update(jnp.asarray(g), state, params)
        params = apply_updates(params, updates)
    m, v, p = np.zeros(5), np.zeros(5), w0.astype(np.float64)
    for t, g in enumerate(grads, start=1):
        g = g + 0.1 * p
        m, v = 0.9 * m + 0.1 * g, 0.999 * v + 0.001 * g * g
        p = p - 1e-2 * (1 - (t - 1) / 6) ** 0.9 * (m / (1 - 0.9 ** t)) / (np.sqrt(v / (1 - 0.999 ** t)) + 1e-8)
    np.testing.assert_allclose(np.asarray(params), p, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="needs params"):
        opt.update(jnp.asarray(grads[0]), state)


def test_paper_protocol_pools_as_the_authors_and_the_cpu_protocol_as_before():
    assert load_config("experiments/paper.py:m5")["model"]["pooling"] == "soft_max"
    assert "pooling" not in load_config("experiments/paper.py:m0")["model"]
    assert "pooling" not in load_config("experiments/cpu.py:m5")["model"]
    assert load_config("experiments/cpu.py:m5_majority_uniform")["model"]["pooling"] == "majority_uniform"
    assert load_config("experiments/paper.py:m5_majority_uniform")["model"]["pooling"] == "majority_uniform"
