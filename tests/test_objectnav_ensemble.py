"""The ensemble's vmapped predictor (rsmp_jax.objectnav.predictors) against each member applied alone,
at toy size (a 32 x 32 map, the UNet at width 0.125): two compiles."""

import jax
import numpy as np

from rsmp_jax.models import build_model
from rsmp_jax.objectnav.predictors import ensemble_predictor

SHAPE = (32, 32, 27)
FAST_COMPILE = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}


def test_the_vmapped_ensemble_matches_each_member_alone():
    model = build_model({"name": "m0", "width": 0.125})
    init = jax.jit(lambda k: model.init(k, SHAPE)).lower(jax.random.key(0)).compile(compiler_options=FAST_COMPILE)
    rng = np.random.default_rng(0)  # init's last layer gives near-uniform outputs: members made to differ
    members = [(jax.tree.map(lambda x: x + rng.normal(0, 0.3, x.shape).astype(x.dtype), p), s)
               for p, s in (init(k) for k in jax.random.split(jax.random.key(1), 3))]
    ego = np.random.default_rng(0).dirichlet(np.ones(SHAPE[-1]), size=SHAPE[:2]).astype(np.float32) * 3.0
    mean, std = ensemble_predictor(model, [p for p, _ in members], [s for _, s in members])(ego)

    def alone(p, s, x):  # one member, no stacking, no vmap
        return jax.nn.softmax(model.apply(p, s, x[None], train=False)[0][0], axis=-1)

    one = jax.jit(alone).lower(*members[0], ego).compile(compiler_options=FAST_COMPILE)
    probs = np.stack([np.asarray(one(p, s, ego / 3.0)) for p, s in members])
    assert mean.shape == std.shape == SHAPE and mean.dtype == std.dtype == np.float32
    np.testing.assert_allclose(mean, probs.mean(axis=0), atol=1e-5)
    np.testing.assert_allclose(std, probs.std(axis=0), atol=1e-5)
    assert std.mean() > 1e-2  # the members differ, so the spread is checked, not only zeros
    np.testing.assert_allclose(mean.sum(axis=-1), 1.0, atol=1e-5)
