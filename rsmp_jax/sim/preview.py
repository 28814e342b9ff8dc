"""Preview figure: a scene's semantic map with an episode's trajectory, and a strip of its frames.

`write_preview(path, scene, episode, max_frames=5)` writes a PNG atomically (rsmp_jax.files): top, the scene map in `rsmp_jax.classes.COLORS` with the body
poses (dots and heading ticks, start in black) and a legend of the classes present; below, for
up to `max_frames` evenly spaced steps, the RGB, depth (metres) and semantic images.
`scene` may be None (a recording without a scene): the map panel then shows the trajectory only.
"""


import numpy as np

from rsmp_jax.classes import COLORS, NAMES, colorize
from rsmp_jax.files import save_figure


def write_preview(path: str, scene, episode, max_frames: int = 5) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    steps = np.unique(np.linspace(0, episode.steps - 1, min(max_frames, episode.steps)).round().astype(int))
    n = len(steps)
    fig = plt.figure(figsize=(2.2 * n + 1, 4.5 + 2.2 * 3), dpi=100)
    grid = fig.add_gridspec(4, n, height_ratios=[2.2, 1, 1, 1])
    ax = fig.add_subplot(grid[0, :])
    poses = episode.poses
    if scene is not None:
        res = scene.resolution
        hs, ws = scene.shape
        # row = y / res with y up: origin "lower", or the map is drawn mirror-imaged (left of the heading on the right)
        ax.imshow(colorize(scene.labels), extent=(0, ws * res, 0, hs * res), origin="lower", interpolation="nearest")
        present = np.unique(scene.labels)
        handles = [Patch(color=COLORS[i] / 255.0, label=NAMES[i]) for i in present]
        ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=6, ncol=2, frameon=False)
        ax.set_title(f"scene {scene.seed}, episode {episode.episode_seed}: {len(scene.rooms)} rooms", fontsize=9)
    ax.plot(poses[:, 0], poses[:, 1], "-", color="black", lw=1)
    ax.scatter(poses[:, 0], poses[:, 1], c=np.arange(len(poses)), cmap="viridis", s=10, zorder=3)
    ax.quiver(poses[:, 0], poses[:, 1], np.cos(poses[:, 2]), np.sin(poses[:, 2]), angles="xy",
              scale_units="xy", scale=4.0, width=0.003, color="black")
    ax.plot(poses[0, 0], poses[0, 1], "o", ms=6, mfc="none", mec="black")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    max_depth = max(float(episode.depth.max()), 1e-3)
    for j, t in enumerate(steps):
        for row, (image, name) in enumerate(((episode.rgb[t], "rgb"), (episode.depth[t], "depth"),
                                             (colorize(episode.semantic[t]), "semantic")), start=1):
            sub = fig.add_subplot(grid[row, j])
            sub.imshow(image, cmap="magma" if name == "depth" else None, vmin=0,
                       vmax=max_depth if name == "depth" else None, interpolation="nearest")
            sub.set_xticks([])
            sub.set_yticks([])
            if j == 0:
                sub.set_ylabel(name + (f"\n0-{max_depth:.1f} m" if name == "depth" else ""), fontsize=8)
            if row == 1:
                sub.set_title(f"step {t}", fontsize=8)
    fig.tight_layout()
    try:
        save_figure(fig, path)
    finally:
        plt.close(fig)
