"""The shipped model: one trained map predictor inside the package, which `rsmp predict` uses when
no --run-dir is given (docs/training.md, "The shipped model").

    ship_run("runs/cpu-m5-s0")        # `rsmp ship --run-dir R`: installs R's model into SHIPPED
    config, model, params, state, step = load_model(None)   # the shipped model; UserError if none
    load_model("runs/cpu-m5-s0")      # a run directory (its checkpoint), or a shipped-model folder

SHIPPED = rsmp_jax/pretrained/, package data (pyproject.toml), committed, read without any download:
- model.npz: the parameters and batch-norm statistics only (no optimiser moments), in
  rsmp_jax.train.checkpoint's format (named arrays, JSON header with the run's checkpoint meta and
  "run", the source run's folder name, a SHA-256; `np.load(path, allow_pickle=False)` reads it);
- config.json: the run's config; metrics-test.json: its test scores (`rsmp eval`);
- README.md: provenance (run, step, test scores, the command that installed it).
Only a finished, test-evaluated run of a trainable model is shipped; model.npz is written last,
and its meta must match config.json (check_checkpoint_meta), so a half-finished install is refused.
"""

import json
from pathlib import Path

import jax

from rsmp_jax.errors import UserError
from rsmp_jax.files import check_writable, make_folder, write_text
from rsmp_jax.train import rundir
from rsmp_jax.train.checkpoint import load_checkpoint, read_meta, save_checkpoint
from rsmp_jax.train.loop import check_checkpoint_meta, load_trained, read_model

SHIPPED = Path(__file__).resolve().parents[1] / "pretrained"
MODEL, METRICS = "model.npz", "metrics-test.json"


def model_files(*sources) -> list:
    """The files a model is read from, of run directories or shipped-model folders (None: the shipped
    model): outputs must never overwrite them."""
    folders = [Path(SHIPPED if source is None else source) for source in sources]
    return [folder / name for folder in folders for name in (rundir.CONFIG, rundir.CHECKPOINT, MODEL, METRICS)]


def is_shipped(folder) -> bool:
    return (Path(folder) / MODEL).is_file()


def installed_run():
    """-> the run folder name the shipped model came from (e.g. "cpu_4x-m0-s0", as `rsmp ship` recorded
    it), or None when none is installed."""
    return read_meta(SHIPPED / MODEL)["run"] if is_shipped(SHIPPED) else None


def shipped_from(run_name: str):
    """-> SHIPPED when the shipped model is the final checkpoint of the run folder named `run_name`, else None."""
    return SHIPPED if installed_run() == run_name else None


def load_model(source=None) -> tuple:
    """-> (config, model, params, state, step) of `source`: None = the shipped model, a folder
    holding model.npz = a shipped-model folder, otherwise a run directory (load_trained)."""
    if source is not None and not is_shipped(source):
        return load_trained(source)
    folder = Path(SHIPPED if source is None else source)
    if not is_shipped(folder):
        raise UserError(f"no shipped model is installed ({folder} holds no {MODEL}); pass --run-dir RUN "
                        "(a run of yours), or install one with `rsmp ship --run-dir RUN` (docs/training.md)")
    config, model, key, shape = read_model(folder)
    like = jax.eval_shape(lambda k: dict(zip(("params", "state"), model.init(k, shape))), key)
    tree, meta = load_checkpoint(folder / MODEL, like)
    check_checkpoint_meta(folder / MODEL, meta, config)
    return config, model, tree["params"], tree["state"], meta["step"]


def provenance(run_dir: Path, config: dict, meta: dict, metrics: dict) -> str:
    scores = {subset: metrics[subset] for subset in ("all", "unobserved")}
    line = "; ".join(f"{subset}: mIoU {100 * s['mIoU']:.2f} %, mF1 {s['mF1']:.4f}, mAcc {100 * s['mAcc']:.2f} %"
                     for subset, s in scores.items())
    return (f"# The shipped map predictor\n\n"
            f"`{config['name']}` (model `{config['model']['name']}`, width {config['model'].get('width')}), "
            f"seed {config['train']['seed']}, step {meta['step']} of {meta['total_steps']}: the checkpoint of the "
            f"run `{run_dir.name}` (its record, with the training log and val curve: "
            f"`experiments/results/runs/{run_dir.name}/`), installed by `rsmp ship --run-dir {run_dir}`.\n\n"
            f"Test split of its dataset (`{config['data']['root']}`, {metrics['maps']} maps), {line} "
            f"(metrics-test.json; the tables in `experiments/results/` put it beside the other methods).\n\n"
            f"Used by `rsmp predict` when no --run-dir is given; files: model.npz (parameters and batch-norm "
            f"statistics, numpy, allow_pickle=False), config.json, metrics-test.json.\n")


def ship_run(run_dir, out=None) -> Path:
    """Install run_dir's finished, test-evaluated model into `out` (default SHIPPED) -> `out`."""
    run_dir, out = Path(run_dir), Path(SHIPPED if out is None else out)
    check_writable(out, "--out", folder=True)
    config, model, _, _ = read_model(run_dir)
    if not model.trainable:
        raise UserError(f"{run_dir}: model {config['model']['name']!r} has nothing trained; ship a trained run")
    ckpt = run_dir / rundir.CHECKPOINT
    if not ckpt.is_file():
        raise UserError(f"{run_dir}: no checkpoint; train it first (`rsmp train --run-dir {run_dir} ...`)")
    meta = read_meta(ckpt)
    if meta["step"] < meta["total_steps"]:
        raise UserError(f"{run_dir}: the run is unfinished (step {meta['step']} of {meta['total_steps']}); "
                        "finish it first")
    metrics_file = run_dir / METRICS
    metrics = json.loads(metrics_file.read_text()) if metrics_file.is_file() else None
    if metrics is None or metrics.get("step") != meta["step"]:
        raise UserError(f"{run_dir}: no test metrics of step {meta['step']}; evaluate it first "
                        f"(`rsmp eval --run-dir {run_dir} --split test`)")
    config, _, params, state, _ = load_trained(run_dir)
    make_folder(out)
    write_text(out / rundir.CONFIG, (run_dir / rundir.CONFIG).read_text())
    write_text(out / METRICS, metrics_file.read_text())
    write_text(out / "README.md", provenance(run_dir, config, meta, metrics))
    save_checkpoint(out / MODEL, {"params": params, "state": state}, {**meta, "run": run_dir.name})
    return out

