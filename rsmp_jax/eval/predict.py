"""`rsmp predict`: a trained model's predictions for maps from an .npz or an MCAP recording.

    out, npz = predict_file(run_dir, "rec.mcap", out="pred.mcap", start=0, count=None, recording=None, beside=())

The model: `run_dir` (a run directory's checkpoint, or a shipped-model folder), or None for the
model shipped in the package (rsmp_jax.eval.shipped; a clear error when none is installed).
Input: an .npz with "map" (N, H, W, 27) and optional "labels", "observed" (a dataset shard, or
`rsmp accumulate`'s maps.npz, which also holds the placement: "poses", "stamps", "resolution",
"frame"), or an .mcap recording accumulated as `rsmp accumulate` does (`recording`: the keyword
arguments of `data.recording.recording_maps` — mapping settings, topics and frames, stride,
mpcat40 — default topics when None). Maps [start, start + count) (count None: through the last
map, so a recording's last, most observed frames are never left out) are renormalised (shards
store float16, which rounds each cell's sum) and run through the model (jit, eval mode).
Outputs, checked for writability before anything is computed:
- `out` (default RUN_DIR/predictions/<input>.png, or predictions/<input>.png in the current folder
  for a shipped model), by its suffix:
  .png: `figures.save_panels` (input, argmax prediction, ground truth when known) of at most
  PANEL_ROWS of the maps, evenly spaced, the last included, with one more prediction column per
  model in `beside` (run directories or shipped-model folders; None = the shipped model);
  .mcap: per map, the input and the prediction as nav_msgs/OccupancyGrid and foxglove.Grid in the
  world frame (rsmp_jax.data.map_mcap), which needs the placement (a recording, or an .npz with it);
- beside it, the same name with .npz, what a robot needs (of the main model only):
  "probabilities" (N, H, W, 27) float32,
  the predicted class distribution of each cell (softmax of the logits); "prediction" (N, H, W)
  uint8, its argmax; "map" (N, H, W, 27) float32, the input; "index" (N,) int64, each map's
  index in the input (a recording's step when the stride is 1); "observed" and "labels" when
  the input has them; and, when the placement is known, "poses" (N, 3) world (x, y, yaw) of the
  body at each map's centre cell (m, rad), "stamps" (N,) ns, "resolution" () m per cell and
  "frame" () the world frame's name.
"""

import json
from pathlib import Path

import jax
import numpy as np

from rsmp_jax.data.map_mcap import PLACEMENT, read_placement
from rsmp_jax.errors import UserError
from rsmp_jax.eval.figures import read_maps, save_panels
from rsmp_jax.files import check_writable, write_npz
from rsmp_jax.eval.shipped import is_shipped, load_model, model_files


PER_MAP = ("map", "labels", "observed", "poses", "stamps")
PANEL_ROWS = 16


def read_input(path, recording=None) -> dict:
    """{"map", "labels"?, "observed"?, and the placement "poses", "stamps", "resolution", "frame" when
    known} of an .npz or an MCAP recording."""
    if str(path).endswith(".mcap"):
        from rsmp_jax.data.recording import recording_maps

        arrays = recording_maps(path, **(recording or {"mapping": {}}))[0]
        return {k: arrays[k] for k in ("map", "labels", "observed", *PLACEMENT) if k in arrays}
    data = read_maps(path)
    return {**data, **read_placement(path, len(data["map"]))}


_APPLY = {}  # model config (JSON) -> its jitted eval-mode apply, so loading a model again does not recompile
CHUNK = 4  # maps per call, the last chunk padded: one compiled shape for any number of maps


def load_predictor(source) -> tuple:
    """-> (config, predict) of a run directory or a shipped-model folder (None: the shipped model):
    predict(maps (N >= 1, H, W, C) probabilities) -> (N, H, W, C) logits, jitted, CHUNK maps a call
    (in eval mode every map's prediction is its own, so padding changes nothing)."""
    config, model, params, state, _ = load_model(source)
    key = json.dumps(config["model"], sort_keys=True)
    if key not in _APPLY:
        _APPLY[key] = jax.jit(lambda p, s, m: model.apply(p, s, m, train=False)[0])
    apply = _APPLY[key]

    def predict(maps):
        maps = normalised(maps)
        padded = np.concatenate([maps, np.repeat(maps[-1:], -len(maps) % CHUNK, axis=0)])
        logits = [np.asarray(apply(params, state, padded[i:i + CHUNK])) for i in range(0, len(padded), CHUNK)]
        return np.concatenate(logits)[:len(maps)]

    return config, predict


def normalised(maps) -> np.ndarray:
    """float32 maps whose cells sum to 1 (shards store float16, which rounds each cell's sum)."""
    maps = np.asarray(maps, np.float32)
    return maps / maps.sum(axis=-1, keepdims=True)


def model_title(source, config: dict) -> str:
    """A column title: where the model comes from and its config, e.g. "shipped: cpu.py:m5, seed 0"."""
    where = "shipped" if source is None else Path(source).name
    return f"{where}: {config['name']}, seed {config['train']['seed']}"


def panel_rows(n: int) -> np.ndarray:
    """At most PANEL_ROWS of n maps, evenly spaced, the first and the last included."""
    return np.unique(np.linspace(0, n - 1, min(n, PANEL_ROWS)).round().astype(int))


def predict_file(run_dir, path, out=None, start: int = 0, count=None, recording=None, beside=()) -> tuple:
    if start < 0 or (count is not None and count < 1):
        raise UserError(f"--start must be >= 0 and --count >= 1, got --start {start} --count {count}")
    shipped = run_dir is None or is_shipped(run_dir)  # never write into the package's folder
    folder = Path("predictions") if shipped else Path(run_dir) / "predictions"
    out = Path(out) if out else folder / f"{Path(path).stem}.png"
    inputs = [path, *model_files(run_dir, *beside)]
    check_writable(out, "--out", folder=False, inputs=inputs)    # first: an output onto an input says so
    if out.suffix not in (".png", ".mcap"):
        raise UserError(f"--out {out}: give a .png (panels) or an .mcap (maps in the world frame) path")
    if beside and out.suffix == ".mcap":
        raise UserError(f"--beside adds PNG columns; it does not go with --out {out} (an .mcap holds one model's maps)")
    check_writable(out.with_suffix(".npz"), "--out", folder=False, inputs=inputs)
    models = [(source, *load_predictor(source)) for source in (run_dir, *beside)]
    titles = [model_title(source, config) for source, config, _ in models]
    if len(set(titles)) < len(titles):
        raise UserError(f"--beside: a model given twice ({', '.join(titles)})")
    data = read_input(path, recording)
    for title, (_, config, _) in zip(titles, models):
        if list(data["map"].shape[1:]) != config["data"]["map_shape"]:
            raise UserError(f"{path}: maps are {list(data['map'].shape[1:])}, {title} expects "
                            f"{config['data']['map_shape']}")
    if out.suffix == ".mcap" and "poses" not in data:
        raise UserError(f"{path}: no placement of the maps (poses, stamps, resolution, frame) for --out {out}: give "
                        "a recording, or the maps.npz of `rsmp accumulate`")
    chosen = slice(start, None if count is None else start + count)
    data = {k: v[chosen] if k in PER_MAP else v for k, v in data.items()}
    if not len(data["map"]):
        raise UserError(f"{path}: no maps from index {start} (it holds fewer)")
    maps = normalised(data["map"])
    probabilities = np.asarray(jax.nn.softmax(models[0][2](maps), axis=-1), np.float32)
    prediction = probabilities.argmax(axis=-1).astype(np.uint8)
    if out.suffix == ".mcap":
        from rsmp_jax.data.map_mcap import write_maps_mcap

        write_maps_mcap(out, maps, data["poses"], data["stamps"], float(data["resolution"]), str(data["frame"]),
                        observed=data.get("observed"), predicted=probabilities)
    else:
        rows = panel_rows(len(maps))
        columns = dict(zip(titles, [prediction[rows]] + [predict(maps[rows]).argmax(axis=-1)
                                                         for _, _, predict in models[1:]]))
        save_panels(out, maps[rows], columns if beside else prediction[rows],
                    labels=None if "labels" not in data else data["labels"][rows],
                    observed=None if "observed" not in data else data["observed"][rows],
                    row_titles=[f"map {start + i}" for i in rows])
    arrays = {"probabilities": probabilities, "prediction": prediction, "map": maps,
              "index": np.arange(start, start + len(maps), dtype=np.int64),
              **{k: data[k] for k in ("observed", "labels", *PLACEMENT) if k in data}}
    write_npz(out.with_suffix(".npz"), arrays, compressed=True)
    return out, out.with_suffix(".npz")
