"""The paper's qualitative figures from trained runs: methods side by side (Fig. 8) and one
episode step by step (Fig. 9).

    comparison_figure(runs_root, protocol, out)   # input | SSCNav (two inits) | M0 | ours | truth, on test houses
    episode_figure(runs_root, protocol, out)      # one test episode's samples, step by step, M5

Runs are `runs_root/<protocol>-<variant>-s<seed>` as `rsmp ablation` names them (checkpoints, or the
model folder `rsmp ship --out` writes, are needed, so these run where the runs are, not from the records;
a run whose final checkpoint is the shipped model, rsmp_jax/pretrained/, is read from there when its
folder holds neither). Maps come from the test split of the runs' dataset, read in shard order: Fig. 8
takes the last sample of `count` different houses, Fig. 9 every sample of the first episode. Each
figure's title names the protocol.
"""

from pathlib import Path

import numpy as np

from rsmp_jax.data.dataset import open_split
from rsmp_jax.data.shards import read_shard
from rsmp_jax.errors import UserError
from rsmp_jax.eval.figures import save_panels
from rsmp_jax.eval.predict import load_predictor, normalised
from rsmp_jax.eval.shipped import is_shipped, shipped_from

METHODS = (("SSCNav", "sscnav"), ("SSCNav, zero-init", "sscnav_zero_init"), ("M0", "m0"), ("Ours (M5)", "m5"))
SPLIT = "test"


def _run_dir(runs_root, protocol: str, variant: str, seed: int) -> Path:
    """The run's folder (with its checkpoint, or its model as `rsmp ship --out` writes it), else the shipped
    model when that is the run's final checkpoint."""
    run_dir = Path(runs_root) / f"{protocol}-{variant}-s{seed}"
    if (run_dir / "checkpoint.npz").is_file() or is_shipped(run_dir):
        return run_dir
    shipped = shipped_from(run_dir.name)
    if shipped is not None:
        print(f"{run_dir}: no checkpoint; using the shipped model, that run's final one ({shipped})")
        return shipped
    raise UserError(f"{run_dir}: no trained run (make it with `make ablation VARIANTS={variant} SEEDS={seed}`)")


def _test_samples(config: dict) -> dict:
    """Every test sample of the run's dataset, in shard order (numpy arrays of shards.DTYPES)."""
    split = open_split(config["data"]["root"], SPLIT)
    parts = [read_shard(Path(config["data"]["root"]) / SPLIT / s["file"], split.map_shape)
             for s in split.manifest["splits"][SPLIT]["shards"]]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def comparison_figure(runs_root, protocol: str, out, methods=METHODS, seed: int = 0, count: int = 6) -> Path:
    predictors = {label: load_predictor(_run_dir(runs_root, protocol, variant, seed)) for label, variant in methods}
    samples = _test_samples(next(iter(predictors.values()))[0])
    last = {}
    for i, scene in enumerate(samples["scene_seed"]):
        last[int(scene)] = i  # the last sample of each house: its most observed map
    chosen = np.array(list(last.values())[:count])
    maps = normalised(samples["map"][chosen])
    predictions = {label: predict(maps).argmax(-1) for label, (_, predict) in predictors.items()}
    save_panels(out, maps, predictions, labels=samples["labels"][chosen], observed=samples["observed"][chosen],
                row_titles=[f"house {samples['scene_seed'][i]}" for i in chosen],
                title=f"Fig. 8, {protocol} protocol, seed {seed}: test houses, the last (most observed) map of each")
    return Path(out)


def episode_figure(runs_root, protocol: str, out, variant: str = "m5", seed: int = 0) -> Path:
    config, predict = load_predictor(_run_dir(runs_root, protocol, variant, seed))
    samples = _test_samples(config)
    chosen = np.flatnonzero((samples["episode"] == samples["episode"][0])
                            & (samples["scene_seed"] == samples["scene_seed"][0]))
    maps = normalised(samples["map"][chosen])
    save_panels(out, maps, {f"{variant} prediction": predict(maps).argmax(-1)}, labels=samples["labels"][chosen],
                observed=samples["observed"][chosen], row_titles=[f"step {s}" for s in samples["step"][chosen]],
                title=f"Fig. 9, {protocol} protocol, seed {seed}: one test episode step by step, {variant}")
    return Path(out)
