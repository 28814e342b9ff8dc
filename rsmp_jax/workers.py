"""Worker processes for data generation: spawned (JAX does not survive fork), one XLA thread each.

    with worker_pool(2) as pool:
        for result in pool.imap(fn, jobs): ...

The workers are the parallelism, so each runs XLA single-threaded on the CPU; `fn` and the jobs
must be picklable (module-level functions and plain data).
"""

import multiprocessing
import os


def single_thread_xla() -> None:
    """Process initializer: one XLA CPU thread (set before jax is imported in the worker)."""
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1").strip()
    os.environ.setdefault("JAX_PLATFORMS", "cpu")


def worker_pool(workers: int):
    """A multiprocessing Pool of `workers` spawned single-thread processes (a context manager)."""
    return multiprocessing.get_context("spawn").Pool(workers, initializer=single_thread_xla)
