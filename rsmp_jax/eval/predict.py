"""`rsmp predict`: a trained run's predictions for maps from an .npz or an MCAP recording, as panels.

    out = predict_file(run_dir, "shard.npz", out=None, start=0, count=4)   # writes a PNG, returns its path

Input: an .npz with "map" (N, H, W, 27) and optional "labels", "observed" (a dataset shard, or
`rsmp accumulate`'s maps.npz), or an .mcap recording accumulated as `rsmp accumulate` does
(default topics). Maps [start, start + count) are renormalised (shards store float16, which rounds
each cell's sum), run through the model (jit, eval mode) and drawn by `figures.save_panels`
(input, argmax prediction, ground truth when known). Default out: RUN_DIR/predictions/<input>.png.
"""

from pathlib import Path

import jax
import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.eval.figures import read_maps, save_panels
from rsmp_jax.train.loop import load_trained


def read_input(path) -> dict:
    """{"map", "labels"?, "observed"?} of an .npz or an MCAP recording."""
    if str(path).endswith(".mcap"):
        from rsmp_jax.data.recording import recording_maps

        return recording_maps(path, mapping={})[0]
    return read_maps(path)


def load_predictor(run_dir) -> tuple:
    """-> (config, predict): predict(maps (N, H, W, C) probabilities) -> (N, H, W, C) logits, jitted."""
    config, model, params, state, _ = load_trained(run_dir)
    apply = jax.jit(lambda p, s, m: model.apply(p, s, m, train=False)[0])
    return config, lambda maps: np.asarray(apply(params, state, normalised(maps)))


def normalised(maps) -> np.ndarray:
    """float32 maps whose cells sum to 1 (shards store float16, which rounds each cell's sum)."""
    maps = np.asarray(maps, np.float32)
    return maps / maps.sum(axis=-1, keepdims=True)


def predict_file(run_dir, path, out=None, start: int = 0, count: int = 4) -> Path:
    config, predict = load_predictor(run_dir)
    data = read_input(path)
    if list(data["map"].shape[1:]) != config["data"]["map_shape"]:
        raise UserError(f"{path}: maps are {list(data['map'].shape[1:])}, the run expects {config['data']['map_shape']}")
    chosen = slice(start, start + count)
    data = {k: v[chosen] for k, v in data.items()}
    if not len(data["map"]):
        raise UserError(f"{path}: no maps from index {start} (it holds fewer)")
    maps = normalised(data["map"])
    out = Path(out) if out else Path(run_dir) / "predictions" / f"{Path(path).stem}.png"
    save_panels(out, maps, predict(maps).argmax(axis=-1), labels=data.get("labels"), observed=data.get("observed"))
    return out
