"""Data parallelism with jax.sharding: the batch is split over a 1-D "data" mesh, the train state
is replicated, and XLA inserts the gradient all-reduce (and the batch-norm statistics' reductions).

    mesh = data_mesh()                      # every device of every process, axis "data"
    train_state = put_replicated(train_state, mesh)
    batch = put_batch(host_batch, mesh)     # host_batch: the GLOBAL batch, numpy, leading axis B

Single host: `jax.devices()` are the local devices (several CPU devices for tests with
XLA_FLAGS=--xla_force_host_platform_device_count=N). Multi-host: call `jax.distributed.initialize()`
first (docs/training.md); every process then reads the same global batch (the batching is
deterministic by seed) and contributes its own rows, so results do not depend on the host count.
The global batch size must be a multiple of the device count.
"""

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from rsmp_jax.errors import UserError

AXIS = "data"


def data_mesh(devices=None) -> Mesh:
    devices = jax.devices() if devices is None else devices
    return Mesh(np.asarray(devices), (AXIS,))


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec())


def batch_sharded(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec(AXIS))


def check_batch_size(batch_size: int, mesh: Mesh, where: str) -> None:
    if batch_size % mesh.size:
        raise UserError(f"{where}: batch size {batch_size} is not a multiple of the {mesh.size} devices")


def put_replicated(tree, mesh: Mesh):
    return jax.device_put(tree, replicated(mesh))


def put_batch(batch: dict, mesh: Mesh) -> dict:
    """Global host batch -> arrays sharded along the leading axis; this process keeps its rows."""
    sharding = batch_sharded(mesh)
    index, count = jax.process_index(), jax.process_count()

    def put(x):
        x = np.asarray(x)
        rows = x.shape[0] // count
        return jax.make_array_from_process_local_data(sharding, x[index * rows:(index + 1) * rows], x.shape)

    return {name: put(x) for name, x in batch.items()}
