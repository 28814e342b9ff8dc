"""rsmp_jax.train: training map predictors from a config into a run directory.

`config` (training configs, checked), `optim` (Adam as pure functions over pytrees), `step` (the
jitted train step), `sharding` (data parallelism over devices), `checkpoint` (atomic, checked
.npz checkpoints), `rundir` (what a run directory holds), `loop` (`train(config, run_dir)`,
resumable), `commands` (`rsmp train`). See docs/training.md.
"""
