"""Bring your own recording: an MCAP file -> accumulated maps (npz) and PNGs (`rsmp accumulate`).

`recording_maps(path, mapping, topics, stride=1, mpcat40=False)` -> (arrays, summary), and
`accumulate_recording(path, out, mapping, topics, every=1, stride=1, mpcat40=False)`, which writes them:
- reads the episode with `rsmp_jax.data.mcap_io.read_episode(path, topics)` (topics and frame
  names configurable: `Topics`), keeps every `stride`-th frame, converts mpcat40 semantic ids
  to our 27 classes if asked (`rsmp_jax.data.mpcat40`; refused for a recording that names a scene
  seed, which rsmp simulate made with our classes), validates it (UserError naming the file
  and step) and accumulates it with MapConfig(**mapping), the canvas enlarged to cover the
  whole trajectory (its distance from the first pose + depth_max, on each side), at most
  max_canvas_size cells (`episodes.fit_canvas`: a pose beyond it is refused as an outlier);
- if the recording names a scene seed (the simulator's recordings do), regenerates the scene
  and adds the ground-truth crops and the agreement on observed cells;
- writes, atomically, out/maps.npz: "map" (T, H, W, 27) float32, "observed" (T, H, W) bool,
  "poses" (T, 3) world (x, y, yaw) of the body, "stamps" (T,) ns since the first frame,
  "resolution" () m per cell, "frame" () the world frame's name, and "labels" (T, H, W) uint8 when
  there is ground truth (the keys `rsmp predict` reads); out/maps.png (every `every`-th step, at
  most 16 rows) and out/final.png (the last step); or, when `out` ends in .mcap, that one MCAP of
  the maps in the world frame (rsmp_jax.data.map_mcap). Returns a summary dict.
A trajectory whose moves go sideways or backwards in the body frame (`heading_warning`: the pose's
yaw off by 90 degrees, as when a camera frame is given as the body) is reported on stderr.
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np

from rsmp_jax import locks
from rsmp_jax.checks import check_input_file
from rsmp_jax.data.mcap_io import Topics, read_episode
from rsmp_jax.data.mpcat40 import to_27
from rsmp_jax.errors import UserError
from rsmp_jax.files import remove_stale_temporaries, write_npz
from rsmp_jax.mapping.config import MapConfig
from rsmp_jax.mapping.episodes import accumulate, fit_canvas, ground_truth, validate_episode
from rsmp_jax.sim.generate import generate_scene

MAX_ROWS = 16


def recording_maps(path, mapping: dict, topics=None, stride: int = 1, mpcat40: bool = False):
    """An MCAP recording -> (arrays, summary): the accumulated maps of every `stride`-th frame
    ("map", "observed", "poses", "stamps", and "labels" when the recording names a scene seed)."""
    if stride < 1:
        raise UserError(f"--stride must be >= 1, got {stride}")
    check_input_file(path, "an .mcap recording")
    episode = read_episode(str(path), topics or Topics())
    if mpcat40 and episode.scene_seed >= 0:
        raise UserError(f"{path}: --mpcat40, but the recording names scene seed {episode.scene_seed} (rsmp simulate "
                        "made it): its semantic ids are already our classes (rsmp_jax.classes); leave out --mpcat40")
    keep = slice(None, None, stride)
    semantic = episode.semantic[keep]
    if mpcat40:
        try:
            semantic = to_27(semantic)
        except ValueError as err:
            raise UserError(f"{path}: {err}") from None
    episode = dataclasses.replace(episode, rgb=episode.rgb[keep], depth=episode.depth[keep], semantic=semantic,
                                  poses=episode.poses[keep], stamps=episode.stamps[keep])
    validate_episode(episode, str(path))
    warning = heading_warning(episode.poses)
    if warning:
        print(f"rsmp: warning: {path}: {warning}", file=sys.stderr)
    config = fit_canvas(MapConfig(**mapping), episode.poses, episode.stamps, str(path))
    maps, observed = accumulate(episode, config, str(path))
    arrays = {"map": maps, "observed": observed, "poses": episode.poses, "stamps": episode.stamps,
              "resolution": np.float64(config.resolution), "frame": np.array((topics or Topics()).world_frame)}
    summary = {"steps": episode.steps, "canvas_size": config.canvas_size,
               "observed_fraction_last": float(observed[-1].mean())}
    if episode.scene_seed >= 0:
        scene = generate_scene(episode.scene_seed)
        arrays["labels"] = ground_truth(scene.labels, scene.resolution, episode.poses, config).astype(np.uint8)
        agree = (maps.argmax(-1) == arrays["labels"])[observed]
        summary["observed_agreement"] = float(agree.mean()) if agree.size else None
    return arrays, summary


MIN_MOVE_M = 0.05  # moves shorter than this (turning on the spot, jitter) say nothing about the heading


def heading_warning(poses, share: float = 0.5):
    """A line saying the yaw looks wrong when more than `share` of the moves between frames (those of at
    least MIN_MOVE_M) head more than 45 degrees off the body's x axis (forward), else None.
    poses (T, 3) world (x, y, yaw). A robot that drives sideways or backwards on purpose can ignore it."""
    poses = np.asarray(poses, float)
    step = np.diff(poses[:, :2], axis=0)
    moving = np.hypot(*step.T) >= MIN_MOVE_M
    if moving.sum() < 2:
        return None
    turn = np.exp(1j * (np.arctan2(step[moving, 1], step[moving, 0]) - poses[:-1][moving, 2]))
    off = np.abs(np.degrees(np.angle(turn))) > 45
    if np.mean(off) <= share:
        return None
    return (f"in {off.sum()} of {moving.sum()} moves the body heads {np.degrees(np.angle(turn.mean())):+.0f} degrees "
            "(circular mean) off its x axis (forward): is the pose's yaw that of the robot base (REP 103: x forward)? A "
            "camera frame given as the body turns the map by 90 degrees and smears it; check --pose-topic and "
            "--body-frame")


def accumulate_recording(path, out, mapping: dict, topics=None, every: int = 1, stride: int = 1,
                         mpcat40: bool = False) -> dict:
    """recording_maps, written to `out` holding its lock (a second writer is refused; temporaries of
    killed writers are deleted)."""
    if every < 1:
        raise UserError(f"--every must be >= 1, got {every}")
    arrays, summary = recording_maps(path, mapping, topics, stride, mpcat40)
    out = Path(out)
    if out.suffix == ".mcap":  # the maps in the world frame, for ROS 2 / Foxglove (rsmp_jax.data.map_mcap)
        from rsmp_jax.data.map_mcap import write_maps_mcap

        write_maps_mcap(out, arrays["map"], arrays["poses"], arrays["stamps"], float(arrays["resolution"]),
                        str(arrays["frame"]), observed=arrays["observed"])
        summary.update(npz=None, png=None, mcap=str(out))
        return summary
    out.mkdir(parents=True, exist_ok=True)
    with locks.hold(out, "output folder"):
        remove_stale_temporaries(out)
        _write_outputs(out, arrays, summary, every)
    summary.update(npz=str(out / "maps.npz"), png=str(out / "maps.png"))
    return summary


def _write_outputs(out: Path, arrays: dict, summary: dict, every: int) -> None:
    """out/maps.npz, out/maps.png (every `every`-th step, at most MAX_ROWS) and out/final.png."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rsmp_jax.data.stats import render_pair_row, save_png

    maps, observed, steps_total = arrays["map"], arrays["observed"], summary["steps"]
    write_npz(out / "maps.npz", arrays, compressed=True)
    labels = arrays.get("labels")
    steps = list(range(0, steps_total, every))[-MAX_ROWS:]
    for name, chosen in (("maps.png", steps), ("final.png", [steps_total - 1])):
        cols = 2 if labels is not None else 1
        fig, axes = plt.subplots(len(chosen), cols, figsize=(2.3 * cols * (1 + (name == "final.png")),
                                                                2.3 * len(chosen) * (1 + (name == "final.png"))),
                                 squeeze=False)
        for row, t in zip(axes, chosen):
            render_pair_row(row, maps[t], None if labels is None else labels[t], observed[t], f"step {t}")
        save_png(fig, out / name)
        plt.close(fig)
