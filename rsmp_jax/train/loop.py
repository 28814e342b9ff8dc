"""The training loop: config + run directory -> trained checkpoint, resumable bit for bit.

    train(config, run_dir)                     # builds the model and opens the train split
    fit(config, run_dir, model, split)         # the loop itself, for any model/split honouring
                                               # the rsmp_jax.models / rsmp_jax.data contracts

Batches come from `split.batches(batch_size, seed, epoch)`, deterministic in (seed, epoch), so a
run resumed from its checkpoint at step s (epoch s // steps_per_epoch) skips the first
s % steps_per_epoch batches of that epoch and continues exactly as if never stopped. Metrics stay
on the device and are fetched (one host sync for all the steps since the last) at every log step,
before every checkpoint and after the first step; each step's are checked there: a NaN or inf, or
a loss above DIVERGED times the run's first (a diverging run, e.g. too large a learning rate),
stops the run with a UserError naming the step, and the last good checkpoint stays as it was. A
train state that could not fit in memory is refused before it is allocated.
A checkpoint is written every `checkpoint_every` steps and at the end; the log every `log_every`
steps. A stop request also writes one, after the step in flight, so a short run keeps its steps:
SIGINT or SIGTERM (a second SIGINT stops at once, keeping only the last checkpoint) or the time cap
`max_seconds` (wall time since `fit` began); the summary then says "stopped" (the signal's name or
"time cap") and the same command resumes. With several hosts (jax.distributed, docs/training.md) every process runs this loop on the same run directory (a
shared file system) and process 0 alone writes the log and the checkpoints.
"""

import contextlib
import hashlib
import json
import math
import os
import signal
import threading
import time
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

from rsmp_jax.checks import check_memory
from rsmp_jax.errors import UserError
from rsmp_jax.files import writing
from rsmp_jax.train import rundir
from rsmp_jax.train.checkpoint import load_checkpoint, save_checkpoint
from rsmp_jax.train.config import canonical, check_config
from rsmp_jax.train.optim import adam, from_train_config
from rsmp_jax.train.sharding import check_batch_size, data_mesh, put_batch, put_replicated
from rsmp_jax.train.step import init_train_state, make_train_step

DIVERGED = 100.0  # a loss this many times the run's first (at least 1) means the run diverged


def open_checked_split(config: dict, split_name: str):
    """The dataset split named in the config, its map shape checked against the config."""
    from rsmp_jax.data.dataset import open_split

    root = config["data"]["root"]
    split = open_split(root, split_name)
    check_map_shape(split, config, f"{root}/{split_name}")
    return split


def check_map_shape(split, config: dict, where: str) -> None:
    want, got = tuple(config["data"]["map_shape"]), tuple(split.map_shape)
    if got[-1:] != want[-1:]:
        raise UserError(f"{where}: maps have {got[-1]} classes, the config expects {want[-1]}")
    if got != want:
        raise UserError(f"{where}: maps are {got[0]}x{got[1]}, the config expects {want[0]}x{want[1]}")


def build_model(config: dict):
    from rsmp_jax.models import build_model as build

    return build(config["model"])


@contextlib.contextmanager
def stop_requests():
    """Yield a dict whose "stopped" becomes the signal's name on the first SIGINT or SIGTERM (the loop
    then checkpoints and returns); a second SIGINT raises KeyboardInterrupt. Handlers are restored on exit;
    outside the main thread (where signals cannot be caught) nothing is installed."""
    request = {"stopped": None}
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def handle(number, frame):
        if request["stopped"] is not None and number == signal.SIGINT:
            raise KeyboardInterrupt
        request["stopped"] = signal.Signals(number).name

    previous = {number: signal.signal(number, handle) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield request
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def train(config: dict, run_dir, *, progress: bool = True, on_checkpoint=None, max_seconds=None) -> dict:
    model = build_model(config)
    if not model.trainable:
        with rundir.locked(run_dir, create=True):
            rundir.claim(run_dir, config)
        print(f"{run_dir}: model {model.name!r} has nothing to train; evaluate it with rsmp eval")
        return {"step": 0, "total_steps": 0}
    return fit(config, run_dir, model, open_checked_split(config, config["data"]["train_split"]), progress=progress,
               on_checkpoint=on_checkpoint, max_seconds=max_seconds)


def fit(config: dict, run_dir, model, split, *, progress: bool = True, devices=None, on_checkpoint=None,
        max_seconds=None) -> dict:
    """Train to the end (or resume and finish, or stop when asked, module docstring); -> {"step",
    "total_steps", last logged metrics, and "stopped" when stopped early}.
    Process 0 holds the run directory's lock throughout (a second `rsmp train` on it exits 2).
    `on_checkpoint(step, total_steps, params, state)`, if given, runs on process 0 after each checkpoint is saved
    (rsmp ablation evaluates the val split there for the training curves)."""
    primary = jax.process_index() == 0  # with several hosts, one writes the log and checkpoints
    if max_seconds is not None and jax.process_count() > 1:
        raise UserError("--max-seconds: one host only (hosts would stop at different steps); stop a multi-host run "
                        "with SIGTERM to every process")
    deadline = None if max_seconds is None else time.monotonic() + max_seconds
    with rundir.locked(run_dir, create=True) if primary else contextlib.nullcontext(), stop_requests() as request:
        return _fit(config, rundir.claim(run_dir, config), model, split, progress, devices, primary, on_checkpoint,
                    lambda: request["stopped"] or ("time cap" if deadline is not None and time.monotonic() >= deadline else None))


def _fit(config: dict, run_dir: Path, model, split, progress: bool, devices, primary: bool, on_checkpoint,
         stop_reason) -> dict:
    tc = config["train"]
    batch_size, seed = tc["batch_size"], tc["seed"]
    mesh = data_mesh(devices)
    check_batch_size(batch_size, mesh, f"{config['name']}: train.batch_size")
    steps_per_epoch = split.num_maps // batch_size
    if steps_per_epoch == 0:
        raise UserError(f"{config['data']['root']}: {split.num_maps} training maps, fewer than one batch of {batch_size}")
    total = tc["epochs"] * steps_per_epoch
    optimizer = from_train_config(tc, steps_per_epoch)
    check_train_state_memory(config, model, optimizer, split.map_shape)
    train_state = init_train_state(model, optimizer, jax.random.PRNGKey(seed), split.map_shape)
    ckpt = run_dir / rundir.CHECKPOINT
    start = 0
    if ckpt.exists():
        train_state, meta = load_checkpoint(ckpt, train_state)
        check_checkpoint_meta(ckpt, meta, config)
        start = meta["step"]
    summary = {"step": start, "total_steps": total}
    if start >= total:
        print(f"{run_dir}: already trained ({start} of {total} steps)")
        return summary
    rundir.truncate_log(run_dir, start)

    train_state = put_replicated(train_state, mesh)
    step_fn = make_train_step(model, optimizer, mesh)
    meta = {"step": start, "total_steps": total, "config": config["name"], "config_sha256": config_digest(config),
            "model": config["model"]}
    step, last_saved = start, start
    window_start, window_step, first, pending, ceiling = time.perf_counter(), start, {}, [], math.inf
    with writing(run_dir / rundir.LOG), open(run_dir / rundir.LOG if primary else os.devnull, "a") as log, \
            tqdm(total=total, initial=start, disable=not progress, desc=config["name"], unit="step",
                 mininterval=1.0, dynamic_ncols=True) as bar:
        for epoch in range(start // steps_per_epoch, tc["epochs"]):
            for index, batch in enumerate(split.batches(batch_size, seed=seed, epoch=epoch)):
                if epoch * steps_per_epoch + index < step:
                    continue  # trained before the checkpoint we resumed from
                train_state, metrics = step_fn(train_state, put_batch(batch, mesh))
                step += 1
                pending.append((step, epoch, metrics))  # left on the device: no host sync per step
                stopped = stop_reason()
                saving = primary and (step % tc["checkpoint_every"] == 0 or step == total or stopped is not None)
                logging = step % tc["log_every"] == 0 or step == total or stopped is not None
                if logging or saving or step == start + 1:  # the one host sync, before any save
                    metrics = fetch_finite(pending, run_dir, ckpt, last_saved, ceiling)
                    pending = []
                if step == start + 1:  # the first step compiles: keep it out of the throughput
                    ceiling = DIVERGED * max(metrics["loss"], 1.0)
                    first = {"first_step_s": time.perf_counter() - window_start}
                    window_start, window_step = time.perf_counter(), step
                if logging:
                    record = {"step": step, "epoch": epoch, **metrics, **first, "time": time.time()}
                    first = {}
                    if step > window_step:
                        record["maps_per_s"] = (step - window_step) * batch_size / (time.perf_counter() - window_start)
                        window_start, window_step = time.perf_counter(), step
                    log.write(json.dumps(record) + "\n")
                    log.flush()
                    bar.set_postfix(loss=f"{metrics['loss']:.4f}", maps_s=f"{record.get('maps_per_s', 0):.1f}")
                    summary.update(record)
                bar.update(1)
                if saving:
                    save_checkpoint(ckpt, jax.device_get(train_state), {**meta, "step": step})
                    last_saved = step
                    if on_checkpoint is not None and stopped is None:
                        on_checkpoint(step, total, train_state["params"], train_state["state"])
                if stopped is not None:
                    return {**summary, "step": step, "stopped": stopped}
    summary["step"] = step
    return summary


def fetch_finite(pending, run_dir, ckpt, last_saved: int, ceiling: float = math.inf) -> dict:
    """Fetch the metrics of the steps run since the last fetch ([(step, epoch, device metrics)]);
    -> the last step's as floats. A NaN or inf, or a loss above `ceiling` -> UserError naming the
    first bad step."""
    for step, epoch, metrics in jax.device_get(pending):
        metrics = {name: float(value) for name, value in metrics.items()}
        bad = sorted(name for name, value in metrics.items() if not np.isfinite(value))
        if bad or metrics["loss"] > ceiling:
            kept = (f"last good checkpoint kept: {ckpt} (step {last_saved})" if ckpt.exists()
                    else "no checkpoint was written")
            what = (f"{bad[0]} is {metrics[bad[0]]}" if bad else f"the loss diverged ({metrics['loss']:.4g}, over "
                    f"{DIVERGED:g} times the first step's; a smaller train.learning_rate may help)")
            raise UserError(f"{run_dir}: {what} at step {step} (epoch {epoch}); training stopped, {kept}")
    return metrics


def check_train_state_memory(config: dict, model, optimizer, map_shape) -> None:
    """UserError when the parameters, their gradients and the optimizer state alone (a lower bound
    of what training needs) exceed the memory available: before anything is allocated."""
    shapes = jax.eval_shape(lambda k: init_train_state(model, optimizer, k, map_shape), jax.random.PRNGKey(0))
    leaves = jax.tree_util.tree_leaves(shapes)
    params = jax.tree_util.tree_leaves(shapes["params"])
    nbytes = sum(x.size * x.dtype.itemsize for x in leaves) + sum(x.size * x.dtype.itemsize for x in params)
    check_memory(nbytes, f"{config['name']}: model {json.dumps(config['model'], sort_keys=True)} "
                         f"({sum(x.size for x in params):,} parameters)",
                 "that is its parameters, their gradients and the optimizer state alone; choose a smaller model "
                 "(model.width)", on_device=True)


def config_digest(config: dict) -> str:
    """sha256 of the canonical config: stored in every checkpoint's meta."""
    return hashlib.sha256(canonical(config).encode()).hexdigest()


def check_checkpoint_meta(ckpt, meta: dict, config: dict) -> None:
    """A checkpoint with the right shapes can still come from another model (lambda, variant) or
    another config of the same model (copied between run directories)."""
    if meta["model"] != config["model"]:
        raise UserError(f"{ckpt}: checkpoint of a different model ({meta['model']}; the run's config says "
                        f"{config['model']})")
    digest = config_digest(config)
    if meta.get("config") != config["name"] or meta.get("config_sha256", digest) != digest:
        raise UserError(f"{ckpt}: checkpoint trained under another config ({meta.get('config')}, sha256 "
                        f"{str(meta.get('config_sha256'))[:12]}; the run's config.json is {config['name']}, sha256 "
                        f"{digest[:12]}); not loaded")


def read_model(folder) -> tuple:
    """-> (config, model, init key, map shape) of a folder's checked config.json (a run directory or
    a shipped-model folder)."""
    config = rundir.read_config(folder)
    check_config(config, str(Path(folder) / rundir.CONFIG))  # edited by hand?
    key, shape = jax.random.PRNGKey(config["train"]["seed"]), tuple(config["data"]["map_shape"])
    return config, build_model(config), key, shape


def load_trained(run_dir) -> tuple:
    """-> (config, model, params, state, step) of a run directory's latest checkpoint; a model with
    nothing to train (no_prediction) needs no checkpoint and gets its init params."""
    config, model, key, shape = read_model(run_dir)
    if not model.trainable:
        params, state = model.init(key, shape)
        return config, model, params, state, 0
    ckpt = Path(run_dir) / rundir.CHECKPOINT
    if not ckpt.exists():
        raise UserError(f"{run_dir}: no checkpoint yet; train it with `rsmp train --run-dir {run_dir} --config ...`")
    like = jax.eval_shape(lambda k: init_train_state(model, adam(config["train"]["learning_rate"]), k, shape), key)
    train_state, meta = load_checkpoint(ckpt, like)
    check_checkpoint_meta(ckpt, meta, config)
    if meta["step"] < meta["total_steps"]:
        print(f"{run_dir}: note: the run is unfinished (step {meta['step']} of {meta['total_steps']})")
    return config, model, train_state["params"], train_state["state"], meta["step"]
