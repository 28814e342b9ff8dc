"""`rsmp eval`: score a run directory's model on a split and write the results beside it.

    result = evaluate_run(run_dir, "test")   # writes DIR/metrics-test.json and DIR/metrics-test.md

result = {"config", "split", "step", "maps", "all": scores, "unobserved": scores}, scores as in
rsmp_jax.eval.metrics. A model with nothing to train (no_prediction) needs only config.json. The run
directory's lock is held throughout (rsmp_jax.train.rundir.locked): not while `rsmp train` runs on it.
"""

from pathlib import Path

from rsmp_jax.eval.evaluator import Evaluator
from rsmp_jax.eval.report import per_class_table
from rsmp_jax.files import write_json, write_text
from rsmp_jax.train.loop import load_trained, open_checked_split
from rsmp_jax.train.rundir import locked


def metrics_path(run_dir, split: str) -> Path:
    return Path(run_dir) / f"metrics-{split}.json"


def evaluate_run(run_dir, split: str, *, batch_size=None, progress: bool = True) -> dict:
    with locked(run_dir):
        config, model, params, state, step = load_trained(run_dir)
        data = open_checked_split(config, split)
        evaluator = Evaluator(data, model, config["train"]["eval_batch_size"] if batch_size is None else batch_size,
                              where=f"{config['data']['root']}/{split}")
        result = {"config": config["name"], "split": split, "step": step,
                  **evaluator.run(params, state, progress=progress)}
        path = metrics_path(run_dir, split)
        write_json(path, result)
        write_text(path.with_suffix(".md"), per_class_table(result, f"{config['name']} on {split}"))
    return result
