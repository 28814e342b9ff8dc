"""Dataset reports: per-class statistics (the paper's Fig. 5) and a preview of samples.

`write_reports(out, manifest)` writes, atomically, into the dataset folder `out`:
- stats.md: per class, over all splits: frequency (% of maps whose ground truth contains the
  class), area ratio (% of all ground-truth cells), and its share of the observed cells; per
  split the counts, the observed fraction and the agreement of the accumulated map's argmax
  with the ground truth on observed cells;
- stats.png: the frequency and area-ratio bars in the class colours;
- preview.png: a few (input, ground truth) pairs from the first shards, in the class colours;
  unobserved input cells are black, the agent is the triangle at the centre facing up.
`render_pair_row(axes, map, labels, observed)` draws one pair and `save_png` writes a figure atomically
(both also used by `rsmp accumulate`).
"""

from pathlib import Path

import numpy as np

from rsmp_jax.classes import COLORS, NAMES, NUM_CLASSES, colorize
from rsmp_jax.files import save_figure, write_text

SPLITS = ("train", "val", "test")


def _class_table(manifest: dict) -> tuple:
    splits = manifest["splits"].values()
    maps = sum(s["num_maps"] for s in splits)
    cells = np.sum([s["stats"]["class_cells"] for s in splits], axis=0).astype(float)
    present = np.sum([s["stats"]["class_maps"] for s in splits], axis=0).astype(float)
    observed = np.sum([s["stats"]["observed_class_cells"] for s in splits], axis=0).astype(float)
    return (100 * present / max(maps, 1), 100 * cells / max(cells.sum(), 1),
            100 * observed / max(observed.sum(), 1))


def stats_markdown(manifest: dict) -> str:
    frequency, area, observed = _class_table(manifest)
    h, w, _ = manifest["map_shape"]
    lines = [f"# Map dataset statistics: protocol {manifest['protocol']['name']}, source {manifest['source']}", "",
             "| split | maps | episodes | scenes | observed cells | argmax = truth on observed cells |",
             "|---|---:|---:|---:|---:|---:|"]
    for split, s in manifest["splits"].items():
        agreement = s["stats"]["observed_agreement"]
        lines.append(f"| {split} | {s['num_maps']} | {s['num_episodes']} | {len(s['scene_seeds'])} | "
                     f"{100 * s['stats']['observed_cells'] / max(s['num_maps'] * h * w, 1):.1f}% | "
                     f"{'-' if agreement is None else f'{100 * agreement:.1f}%'} |")
    lines += ["", "Per class over all splits (the paper's Fig. 5): frequency = % of maps whose ground truth "
              "contains the class; area ratio = % of all ground-truth cells; observed = % of the observed cells.",
              "", "| id | class | frequency | area ratio | observed |", "|---:|---|---:|---:|---:|"]
    for i, name in enumerate(NAMES):
        lines.append(f"| {i} | {name} | {frequency[i]:.2f}% | {area[i]:.3f}% | {observed[i]:.3f}% |")
    return "\n".join(lines) + "\n"


def save_png(fig, path: Path) -> None:
    """Save a matplotlib figure to `path` atomically."""
    save_figure(fig, path, format="png", dpi=110, bbox_inches="tight")


def stats_figure(manifest: dict):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frequency, area, _ = _class_table(manifest)
    fig, axes = plt.subplots(1, 2, figsize=(12, 7), sharey=True)
    ys, colors = np.arange(NUM_CLASSES), COLORS / 255.0
    for ax, values, title in ((axes[0], frequency, "frequency (% of maps)"), (axes[1], area, "area ratio (% of cells, log)")):
        ax.barh(ys, np.maximum(values, 1e-4), color=colors, edgecolor="black", linewidth=0.4)
        ax.set_title(title)
    axes[0].invert_yaxis()  # shared y axis: class 0 on top
    axes[1].set_xscale("log")
    axes[0].set_yticks(ys, NAMES)
    fig.suptitle(f"dataset statistics ({manifest['protocol']['name']}, {sum(s['num_maps'] for s in manifest['splits'].values())} maps)")
    return fig


def input_image(probs: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """(H, W, C) probabilities + (H, W) observed -> (H, W, 3) uint8: argmax colours, black unobserved."""
    return np.where(observed[..., None], colorize(probs.argmax(-1)), 0).astype(np.uint8)


def render_pair_row(axes, probs, labels, observed, title: str = "") -> None:
    h, w = observed.shape
    panels = [(input_image(probs, observed), f"input {title}".strip())]
    if labels is not None:
        panels.append((colorize(labels), "ground truth"))
    for ax, (image, name) in zip(axes, panels):
        ax.imshow(image, interpolation="nearest")
        ax.plot([w // 2], [h // 2], marker="^", color="red", markersize=6, markeredgecolor="black")
        ax.set_title(name, fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])


def preview_figure(samples: list):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = max(len(samples), 1)
    fig, axes = plt.subplots(rows, 2, figsize=(4.4, 2.2 * rows), squeeze=False)
    for row, sample in zip(axes, samples):
        render_pair_row(row, sample["map"], sample["labels"], sample["observed"], sample["title"])
    return fig


def preview_samples(out: Path, manifest: dict, count: int = 6) -> list:
    from rsmp_jax.data.shards import read_shard

    samples = []
    for split in SPLITS:
        shards = manifest["splits"].get(split, {}).get("shards", [])
        if not shards or len(samples) >= count:
            continue
        arrays = read_shard(out / split / shards[0]["file"], tuple(manifest["map_shape"]))
        picks = np.linspace(0, len(arrays["map"]) - 1, min(count // 2, len(arrays["map"]))).astype(int)
        for i in picks:
            samples.append({"map": arrays["map"][i].astype(np.float32), "labels": arrays["labels"][i],
                            "observed": arrays["observed"][i],
                            "title": f"{split} ep {arrays['episode'][i]} step {arrays['step'][i]}"})
    return samples[:count]


def write_reports(out, manifest: dict) -> None:
    import matplotlib.pyplot as plt

    out = Path(out)
    write_text(out / "stats.md", stats_markdown(manifest))
    for name, fig in (("stats.png", stats_figure(manifest)), ("preview.png", preview_figure(preview_samples(out, manifest)))):
        save_png(fig, out / name)
        plt.close(fig)
