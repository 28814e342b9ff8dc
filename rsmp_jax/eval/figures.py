"""Figures of predictions: PNG panels of input map, prediction and ground truth (rsmp_jax.classes.COLORS), per-class bars.

    maps = read_maps("shard.npz")    # {"map": (N, H, W, C) float32, "labels"?: (N, H, W), "observed"?: (N, H, W)}
    save_panels(path, maps["map"], pred, labels=..., observed=...)

One row per map; columns: the input (argmax of the partial map, unobserved cells black), the
prediction (argmax of the logits), the ground truth when known; a legend of the classes shown. Maps
are egocentric (rsmp_jax.frames): every panel marks the robot, in the centre cell facing up.
"""

from pathlib import Path

import numpy as np

from rsmp_jax.checks import check_array, check_input_file, check_probabilities
from rsmp_jax.classes import COLORS, NAMES, colorize
from rsmp_jax.errors import UserError
from rsmp_jax.files import save_figure

UNOBSERVED = np.array([0, 0, 0], np.uint8)  # no class is black
# the qualitative figures of `rsmp figures` (rsmp_jax.campaign.figures), which the tables link: (file, caption)
PANELS = (("figure8-comparison.png", "Fig. 8: input, SSCNav (as released; zero-init), M0, ours (M5) and the truth on test houses"),
          ("figure9-episode.png", "Fig. 9: one test episode predicted step by step by M5"))
SMOOTHING = 9  # training curves: moving mean over this many log records


def read_maps(path) -> dict:
    """An .npz with "map" (N, H, W, C) and optionally "labels" (N, H, W), "observed" (N, H, W), each
    checked (rsmp_jax.checks): "map" finite class probabilities (cells summing to 1), "labels"
    integer class ids, "observed" booleans (or 0/1)."""
    check_input_file(path, "an .npz file (e.g. a dataset shard, or rsmp accumulate's maps.npz)")
    not_npz = what_file_is(path)
    if not_npz:
        raise UserError(f"{path}: not an .npz file ({not_npz}); give an .npz with an array 'map' (N, H, W, {len(NAMES)})")
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in ("map", "labels", "observed") if k in npz.files}
    except Exception as err:  # zipfile and numpy raise many types for bad bytes
        raise UserError(f"{path}: not a readable .npz ({type(err).__name__}: {err})") from None
    if "map" not in data:
        raise UserError(f"{path}: no array named 'map' (N, H, W, {len(NAMES)})")
    maps = data["map"]
    if maps.ndim == 3:
        data = {k: v[None] for k, v in data.items()}
        maps = data["map"]
    if maps.ndim != 4 or maps.shape[-1] != len(NAMES):
        raise UserError(f"{path}: 'map' has shape {maps.shape}, expected (N, H, W, {len(NAMES)})")
    check_probabilities(maps, f"{path}: 'map'")
    for key in ("labels", "observed"):
        if key in data and data[key].shape != maps.shape[:3]:
            raise UserError(f"{path}: '{key}' has shape {data[key].shape}, expected {maps.shape[:3]} "
                            "(one per map cell)")
    if "observed" in data:
        check_array(data["observed"], f"{path}: 'observed'", kind="biu", low=0, high=1)
        data["observed"] = data["observed"].astype(bool)
    labels = data.get("labels")
    if labels is not None:
        check_array(labels, f"{path}: 'labels'", kind="iu")
    if labels is not None and labels.size and (labels.min() < 0 or labels.max() >= len(NAMES)):
        bad = np.unique(labels[(labels < 0) | (labels >= len(NAMES))])
        raise UserError(f"{path}: 'labels' holds {bad[:5].tolist()}, outside 0..{len(NAMES) - 1} "
                        "(mpcat40 ids? convert them: rsmp_jax.data.mpcat40)")
    return data


# the first bytes of the files a user may give by mistake -> what they are
MAGIC = {b"\x89PNG": "a PNG image", b"\xff\xd8\xff": "a JPEG image", b"\x93NUMPY": "a single .npy array, not an .npz",
         b"\x89MCAP": "an MCAP recording (read as one when its name ends in .mcap)", b"%PDF": "a PDF"}


def what_file_is(path) -> str:
    """'' for a zip archive (an .npz), else what the file seems to be, from its first bytes."""
    with open(path, "rb") as f:
        head = f.read(8)
    if head.startswith(b"PK\x03\x04") or head.startswith(b"PK\x05\x06"):
        return ""
    for magic, what in MAGIC.items():
        if head.startswith(magic):
            return f"it is {what}"
    return "empty" if not head else "no zip archive of arrays"


def save_panels(path, maps, pred, *, labels=None, observed=None, row_titles=None, title=None) -> None:
    """One row per map (N, H, W, C): the input, then `pred` (N, H, W) class ids, or one column per
    entry of a {title: (N, H, W)} dict (several methods side by side), then the ground truth;
    `title` above it all (e.g. the protocol)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if observed is None:  # a never-observed cell is uniform
        observed = maps.max(axis=-1) > 1.0 / maps.shape[-1] + 1e-6
    shown = np.where(observed[..., None], colorize(maps.argmax(axis=-1)), UNOBSERVED)
    predictions = pred if isinstance(pred, dict) else {"prediction": pred}
    columns = [("input (unobserved black)", shown)] + [(name, colorize(p)) for name, p in predictions.items()]
    if labels is not None:
        columns.append(("ground truth", colorize(labels)))
    n = len(maps)
    fig, axes = plt.subplots(n, len(columns), figsize=(2.6 * len(columns) + 2.2, 2.6 * n), squeeze=False)
    for row in range(n):
        for col, (heading, images) in enumerate(columns):
            ax = axes[row, col]
            ax.imshow(images[row], interpolation="nearest")
            h, w = images[row].shape[:2]
            ax.plot(w // 2, h // 2, marker="^", ms=6, mfc="red", mec="black", mew=0.6)  # the robot, facing up
            ax.set_xticks([]), ax.set_yticks([])
            if row == 0:
                ax.set_title(heading, fontsize=9)
            if col == 0 and row_titles is not None:
                ax.set_ylabel(row_titles[row], fontsize=8)
    shown_ids = [p.ravel() for p in predictions.values()] + ([labels.ravel()] if labels is not None else [])
    classes = np.unique(np.concatenate(shown_ids))
    per_column = max(1, int(fig.get_figheight() / 0.16))  # legend rows that fit the figure's height
    columns_of_legend = -(-len(classes) // per_column)
    robot = Line2D([], [], linestyle="none", marker="^", ms=6, mfc="red", mec="black", mew=0.6, label="robot (facing up)")
    fig.legend(handles=[robot] + [Patch(facecolor=COLORS[c] / 255.0, edgecolor="0.6", linewidth=0.5, label=NAMES[c])
                                  for c in classes], loc="center right", fontsize=7, frameon=False, ncol=columns_of_legend)
    if title is not None:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1 - 1.6 * columns_of_legend / fig.get_figwidth(), 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def save_per_class_bars(path, series: dict, metric: str, title: str, errors=None) -> None:
    """Grouped bars, one group per class: series = {method: per-class values in [0, 1] or None}
    (like the paper's Figs. 6-7), values drawn in %; errors = {method: per-class standard
    deviations or None} draws error bars (over seeds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(NAMES))
    width = 0.8 / max(len(series), 1)
    fig, ax = plt.subplots(figsize=(14, 4))
    for i, (label, values) in enumerate(series.items()):
        heights = [100 * v if v is not None else 0.0 for v in values]
        spread = (errors or {}).get(label)
        up = None if spread is None else [100 * e if e is not None else 0.0 for e in spread]
        yerr = None if up is None else [np.minimum(up, heights), up]  # a score is never below 0 %: clip the bar there
        ax.bar(x + (i - (len(series) - 1) / 2) * width, heights, width, label=label, yerr=yerr,
               error_kw={"elinewidth": 0.6, "capsize": 1.5})
    ax.set_xticks(x, NAMES, rotation=60, ha="right", fontsize=8)
    ax.set_ylabel(f"{metric} (%)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def moving_mean(steps, values, window: int = SMOOTHING) -> tuple:
    """(steps, values) averaged over `window` consecutive points (fewer when there are fewer), each
    mean drawn at its window's middle step."""
    window = max(1, min(window, len(values)))
    kernel = np.ones(window) / window
    return np.asarray(steps)[window // 2:len(steps) - (window - 1) // 2], np.convolve(values, kernel, mode="valid")


def save_curves(path, val: dict, train: dict, title: str, val_label: str = "val mIoU, all cells (%)",
                levels: dict = None) -> None:
    """Training curves side by side: a val score (by default mIoU over all cells; fractions drawn in %)
    and the training cross-entropy against step (a moving mean over SMOOTHING log records; the
    cross-entropy because every model's loss has it, while M3-M5 add lambda-weighted L_A).
    val, train = {method: (steps, values)}; levels = {reference: value}: dashed lines on the val panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 3.8))
    color = {label: f"C{i}" for i, label in enumerate(dict.fromkeys([*val, *train]))}  # one per method, both panels
    for label, (steps, values) in val.items():
        if len(values):  # a method without a curve (No Prediction) is left out, not given a colour of another
            left.plot(steps, [100 * v for v in values], "o-", ms=3, label=label, color=color[label])
    for label, (steps, values) in train.items():
        if len(values):
            right.plot(*moving_mean(steps, values), lw=0.9, label=label, color=color[label])
    for i, (label, value) in enumerate((levels or {}).items()):
        left.axhline(100 * value, ls="--", lw=0.8, color=f"0.{3 + 2 * i}", label=label)
    left.set(xlabel="step", ylabel=val_label)
    right.set(xlabel="step", ylabel=f"training cross-entropy (mean of {SMOOTHING} logs)")
    left.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
