"""A train step with the batch sharded over two host CPU devices, or over two processes joined by
jax.distributed, equals the one-device step."""

import os
import subprocess
import sys
from pathlib import Path

SCRIPT = """
import jax, numpy as np
from test_train import make_split, tiny_model
from rsmp_jax.train.optim import adam
from rsmp_jax.train.sharding import data_mesh, put_batch, put_replicated
from rsmp_jax.train.step import init_train_state, make_train_step

assert len(jax.devices()) == 2, jax.devices()
model, split, opt = tiny_model(), make_split(8), adam(1e-2)
results, histories = [], []
for devices in (jax.devices()[:1], jax.devices()):
    mesh = data_mesh(devices)
    state = put_replicated(init_train_state(model, opt, jax.random.PRNGKey(0), split.map_shape), mesh)
    step = make_train_step(model, opt, mesh)
    history = []
    for epoch in range(3):
        for batch in split.batches(4, seed=0, epoch=epoch):
            batch = put_batch(batch, mesh)
            assert len(batch["map"].sharding.device_set) == len(devices)
            state, metrics = step(state, batch)
            history.append([float(metrics["loss"]), float(metrics["grad_norm"])])
    assert len(state["params"]["head"]["w"].sharding.device_set) == len(devices)  # replicated
    results.append(jax.device_get(state))
    histories.append(history)
one, two = results
assert int(two["step"]) == 6
# loss and gradient norm per step: a gradient summed instead of averaged over devices shows here
# (Adam's update is scale-free); the parameters after Adam agree to float32 rounding amplified by
# Adam's normalisation of near-zero gradients.
np.testing.assert_allclose(histories[0], histories[1], rtol=1e-5)
for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(two)):
    np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4)
diff = max(float(np.abs(np.asarray(a, float) - np.asarray(b, float)).max()) for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(two)))
print("max difference", diff)
"""


def test_two_device_sharded_step_equals_one_device_step():
    tests = Path(__file__).parent
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu",
           "PYTHONPATH": os.pathsep.join([str(tests), str(tests.parent)])}
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "max difference" in done.stdout


MULTI_HOST = """
import sys
import jax
jax.distributed.initialize(sys.argv[1], 2, int(sys.argv[2]))
import numpy as np
from test_train import make_split, tiny_model
from rsmp_jax.train.checkpoint import named_leaves
from rsmp_jax.train.optim import adam
from rsmp_jax.train.sharding import data_mesh, put_batch, put_replicated
from rsmp_jax.train.step import init_train_state, make_train_step

assert jax.process_count() == 2 and len(jax.devices()) == 2 and len(jax.local_devices()) == 1
model, split, opt = tiny_model(), make_split(8), adam(1e-2)
mesh = data_mesh()
state = put_replicated(init_train_state(model, opt, jax.random.PRNGKey(0), split.map_shape), mesh)
step = make_train_step(model, opt, mesh)
losses = []
for batch in split.batches(4, seed=0, epoch=0):
    state, metrics = step(state, put_batch(batch, mesh))
    losses.append(float(metrics["loss"]))
np.savez(sys.argv[3], losses=losses, **named_leaves(jax.device_get(state["params"])))
"""


def test_two_processes_with_jax_distributed_equal_one_process(tmp_path):
    import socket

    import jax
    import numpy as np

    from rsmp_jax.train.optim import adam
    from rsmp_jax.train.step import init_train_state, make_train_step
    from test_train import make_split, tiny_model

    with socket.socket() as s:
        s.bind(("localhost", 0))
        address = f"localhost:{s.getsockname()[1]}"
    tests = Path(__file__).parent
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": os.pathsep.join([str(tests), str(tests.parent)])}
    env.pop("XLA_FLAGS", None)
    procs = [subprocess.Popen([sys.executable, "-c", MULTI_HOST, address, str(i), str(tmp_path / f"p{i}.npz")],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for i in range(2)]
    outputs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs[0][-2000:] + outputs[1][-2000:]

    model, split, opt = tiny_model(), make_split(8), adam(1e-2)
    state = init_train_state(model, opt, jax.random.PRNGKey(0), split.map_shape)
    step = make_train_step(model, opt)
    losses = []
    for batch in split.batches(4, seed=0, epoch=0):
        state, metrics = step(state, batch)
        losses.append(float(metrics["loss"]))
    for i in range(2):
        with np.load(tmp_path / f"p{i}.npz", allow_pickle=False) as got:
            np.testing.assert_allclose(got["losses"], losses, rtol=1e-5)
            np.testing.assert_allclose(got["head/w"], state["params"]["head"]["w"], rtol=1e-4, atol=1e-4)
            np.testing.assert_allclose(got["conv/w"], state["params"]["conv"]["w"], rtol=1e-4, atol=1e-4)
