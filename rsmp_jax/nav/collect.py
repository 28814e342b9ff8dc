"""Image collection of section 3.2, rendering with the project's renderer, frozen features, cache.

Poses are (N, 3) world (x, y, yaw). The three protocols of the paper:
- PRM: stop every `prm_spacing` m along every lane's centre line and turn a full circle
  (`circle_headings` views).
- 3RM: `rr_poses` poses inside each rotation recognition region's window (its fixed position and
  orientation range), as many with its heading just before or past the window (hard negatives), plus
  `none_poses` anywhere on the lanes that fall outside every region.
- SRM: stations every `srm_spacing` m along every lane, both directions; at each, `srm_per_state` poses in
  each of the nine Table 1 states (around a representative offset and heading of the state; with
  `srm_grid`, at fixed discrete poses, as the paper records them).
PRM and 3RM poses get Gaussian jitter (`jitter`: xy m, yaw degrees); poses where the robot's
disc would touch an obstacle are dropped. Every image is labelled by all three label functions
(regions.py), so each head trains on every image where its label is defined (-1 = undefined).

Splits are spatially disjoint, never by frame (`head_splits`, per head): whole units go to train /
val / test, a unit being a 1 m floor block (the PRM and SRM: whole stations and corridor segments)
or a floor block and a 90 degree yaw sector (the 3RM, whose classes are single places); then every
training pose within 0.5 m and 15 degrees of a held-out pose is dropped (the gap).

A dataset is an .npz: features (N, F) float32 (F = 1280, 2560 or 5632: efficientnet.features), poses (N, 3), prm / rrm / srm (N,) int labels,
protocol (N,) int (0 PRM, 1 3RM, 2 SRM), with sizes["srm_mirror"] also mirror_features (M, F) of the SRM
collection's labelled views flipped left-right and mirror_index (M,), the rows they flip, and "meta", a
JSON string with the feature network's fingerprint and weights digest, the camera and the class
names. `load_dataset` refuses a cache made by another network or weights with a UserError.
"""

import json
import os

import jax
import numpy as np
from tqdm import tqdm

from rsmp_jax.errors import UserError
from rsmp_jax.files import write_npz
from rsmp_jax.nav import efficientnet, regions
from rsmp_jax.nav.building import Building, lanes
from rsmp_jax.nav.regions import SRM_NAMES, Tolerances, rotation_regions, wrap

_features = jax.jit(efficientnet.features, static_argnames="pooling")


def lane_points(lane, spacing: float, margin: float = 0.3) -> np.ndarray:
    """(K, 2) points every `spacing` m along a lane's centre line, `margin` m clear of its ends."""
    s = np.arange(margin, lane.length() - margin + 1e-9, spacing)
    return np.asarray(lane.start) + s[:, None] * lane.direction()


def prm_poses(b: Building, spacing: float, headings: int, rng) -> np.ndarray:
    out = []
    for lane in lanes(b):
        for p in lane_points(lane, spacing):
            yaws = rng.uniform(0, 2 * np.pi) + np.arange(headings) * 2 * np.pi / headings
            out.append(np.column_stack([np.tile(p, (headings, 1)), wrap(yaws)]))
    return np.concatenate(out)


def rrm_poses(b: Building, per_region: int, n_none: int, tol: Tolerances, rng) -> np.ndarray:
    out = []
    for reg in rotation_regions(b):
        h = np.array([np.cos(reg.heading), np.sin(reg.heading)])
        n = np.array([-h[1], h[0]])
        along = rng.uniform(-tol.before, tol.after, per_region)
        lateral = rng.uniform(-tol.lateral, tol.lateral, per_region)
        xy = np.asarray(reg.centre) + along[:, None] * h + lateral[:, None] * n
        yaw = reg.heading + rng.uniform(-tol.yaw_tol, tol.yaw_tol, per_region)
        out.append(np.column_stack([xy, wrap(yaw)]))
        # hard negatives: same heading, just before or past the window (the paper's images
        # "outside the rotation recognition region"), labelled by geometry like everything else;
        # as many as inside and 60% before it: with half as many from 0.6 m on, the 3RM fired
        # 0.5-0.8 m before the door axis in closed loop
        k = per_region
        along = np.where(rng.random(k) < 0.6, rng.uniform(-1.2, -(tol.before + 0.1), k), rng.uniform(tol.after + 0.15, 0.8, k))
        xy = np.asarray(reg.centre) + along[:, None] * h + rng.uniform(-tol.lateral, tol.lateral, k)[:, None] * n
        out.append(np.column_stack([xy, wrap(reg.heading + rng.uniform(-tol.yaw_tol, tol.yaw_tol, k))]))
    rects = np.array([lane.rect() for lane in lanes(b)])
    areas = (rects[:, 2] - rects[:, 0]) * (rects[:, 3] - rects[:, 1])
    none = []
    while sum(len(x) for x in none) < n_none:
        k = rng.choice(len(rects), 4 * n_none, p=areas / areas.sum())
        xy = rng.uniform(rects[k, :2], rects[k, 2:])
        poses = np.column_stack([xy, rng.uniform(-np.pi, np.pi, len(k))])
        none.append(poses[regions.rotation_region(b, poses, tol) == len(rotation_regions(b))])
    out.append(np.concatenate(none)[:n_none])
    return np.concatenate(out)


def srm_poses(b: Building, spacing: float, per_state: int, tol: Tolerances, radius: float, rng, grid: bool = False) -> np.ndarray:
    """Per station and direction, `per_state` poses in each of the nine states: like the paper's
    "images at the same pose state are put together", each state is a representative pose (offset
    halfway into its position bin, heading 20 degrees off for the side orientations) with jitter
    that stays inside the state's bins (random; with `grid`, the paper's discrete poses instead: the
    representative pose itself for per_state = 1, else per_state poses evenly spread over the
    middle half of the jitter range, offset and heading together). Stations: every `spacing` m on every lane, and two on the
    corridor part of each door axis (at 0.2 and 0.6 of the host corridor's half width from its centre
    line), whose side states spread over the whole `door_approaches` strip, 0.05 m past the centre
    bin to 0.1 m short of the corridor's half width: what a robot sees after turning early or late."""
    stations = []  # (lane, points, centre bin half width t, side offset range)
    for lane in lanes(b):
        t = tol.position_frac * lane.half_width
        e_max = max(lane.half_width - radius, t + 0.05)
        stations.append((lane, lane_points(lane, spacing), t, (t + (e_max - t) / 4, e_max - (e_max - t) / 4)))
    for lane, _, hw in regions.door_approaches(b):
        t = tol.position_frac * lane.half_width
        points = np.asarray(lane.start) + np.array([[0.2 * hw], [0.6 * hw]]) * lane.direction()
        stations.append((lane, points, t, (t + 0.05, hw - 0.1)))
    out = []
    side_phi, phi_jit = np.deg2rad(20.0), np.deg2rad(6.0)
    sign_of = {"R": -1.0, "C": 0.0, "L": 1.0}  # a state letter's side, for position and orientation
    for lane, points, t, (e_lo, e_hi) in stations:
        d = lane.direction()
        for p in points:
            for sign in (1.0, -1.0):  # both directions of travel
                dd = sign * d
                normal = np.array([-dd[1], dd[0]])
                for name in SRM_NAMES:
                    side, turn = sign_of[name[1]], sign_of[name[3]]
                    ue = np.linspace(-0.5, 0.5, per_state) if grid and per_state > 1 else np.zeros(per_state) if grid \
                        else rng.uniform(-1, 1, per_state)
                    uphi = ue[::-1] if grid else rng.uniform(-1, 1, per_state)
                    e = side * (e_lo + e_hi) / 2 + ue * (t * 0.6 if side == 0 else (e_hi - e_lo) / 2)
                    phi = turn * side_phi + uphi * (tol.orientation * 0.6 if turn == 0 else phi_jit)
                    xy = p + e[:, None] * normal
                    out.append(np.column_stack([xy, wrap(np.arctan2(dd[1], dd[0]) + phi)]))
    return np.concatenate(out)


def jitter(poses: np.ndarray, xy: float, yaw_deg: float, rng) -> np.ndarray:
    noise = rng.standard_normal(poses.shape) * np.array([xy, xy, np.deg2rad(yaw_deg)])
    out = poses + noise
    out[:, 2] = wrap(out[:, 2])
    return out


def split_units(poses: np.ndarray, block: float, sectors: int) -> np.ndarray:
    """(N,) unit ids: the (x, y) floor block of `block` m and the yaw sector (`sectors` per turn,
    boundaries at yaw 0, 2 pi / sectors, ...: with 4, each recognition window's +-25 degrees
    straddles two sectors) a pose lies in. sectors = 1: whole stations and corridor segments."""
    ij = np.floor(poses[:, :2] / block).astype(np.int64)
    sector = np.floor(np.mod(poses[:, 2], 2 * np.pi) / (2 * np.pi / sectors)).astype(np.int64) % sectors
    return np.unique(np.column_stack([ij, sector]), axis=0, return_inverse=True)[1].reshape(-1)


def grouped_split(units: np.ndarray, labels: np.ndarray, fractions: tuple, seed: int, background: int = -1) -> np.ndarray:
    """(N,) split ids (0 train, 1 val, 2 test) assigning whole units, stratified: a unit's key is
    its most frequent label other than `background` (background if it holds nothing else); per key
    the units are shuffled and cut by `fractions` (train, val), with at least one test unit where
    a key has 2 units and one val unit where it has 4 or more."""
    n_units = units.max() + 1
    counts = np.zeros((n_units, labels.max() + 2), np.int64)
    np.add.at(counts, (units, labels + 1), 1)  # column 0: undefined labels (-1)
    counts[:, 0] = 0
    keyed = counts.copy()
    if background >= 0:
        keyed[:, background + 1] = np.where(keyed.sum(1) > keyed[:, background + 1], 0, keyed[:, background + 1])
    key = keyed.argmax(1)
    rng = np.random.default_rng(seed)
    unit_split = np.zeros(n_units, np.int64)
    for k in np.unique(key):
        members = rng.permutation(np.flatnonzero(key == k))
        n = len(members)
        n_test = max(1, int(round((1 - fractions[0] - fractions[1]) * n))) if n >= 2 else 0
        n_val = max(1, int(round(fractions[1] * n))) if n >= 4 else 0
        unit_split[members[:n_test]] = 2
        unit_split[members[n_test:n_test + n_val]] = 1
    return unit_split[units]


def near_any(a: np.ndarray, b: np.ndarray, gap_m: float, gap_deg: float, chunk: int = 2048) -> np.ndarray:
    """(len(a),) bool: pose a[i] lies within `gap_m` m AND `gap_deg` degrees of some pose of `b`."""
    out = np.zeros(len(a), bool)
    for i in range(0, len(a) if len(b) else 0, chunk):
        d = np.linalg.norm(a[i:i + chunk, None, :2] - b[None, :, :2], axis=-1)
        dyaw = np.abs(wrap(a[i:i + chunk, None, 2] - b[None, :, 2]))
        out[i:i + chunk] = ((d < gap_m) & (dyaw < np.deg2rad(gap_deg))).any(1)
    return out


def enforce_gap(poses: np.ndarray, split: np.ndarray, gap_m: float, gap_deg: float) -> np.ndarray:
    """`split` with every training pose within `gap_m` m AND `gap_deg` degrees of a val or test
    pose set to -1 (unused), so no held-out pose has a near-duplicate in training."""
    out = split.copy()
    train = np.flatnonzero(split == 0)
    out[train[near_any(poses[train], poses[split >= 1], gap_m, gap_deg)]] = -1
    return out


def head_splits(arrays: dict, split_cfg: dict, protocols: dict) -> dict:
    """{head: (N,) split ids} (0 train, 1 val, 2 test, -1 unused: unlabelled, another protocol
    or in the gap) from the poses and labels: grouped_split over split_units (split_cfg["block"],
    split_cfg["sectors"][head]), then enforce_gap (gap_m, gap_deg); only images of the head's
    `protocols` (0 PRM, 1 3RM, 2 SRM collection) are used. The 3RM's background key is "none"."""
    out = {}
    for head in ("prm", "rrm", "srm"):
        labels = np.where(np.isin(arrays["protocol"], protocols[head]), arrays[head], -1)
        use = labels >= 0
        units = split_units(arrays["poses"], split_cfg["block"], split_cfg["sectors"][head])
        background = int(arrays["rrm"].max()) if head == "rrm" else -1
        split = grouped_split(units, labels, (split_cfg["train"], split_cfg["val"]), split_cfg["seed"], background)
        split = np.where(use, split, -1)
        sub = enforce_gap(arrays["poses"][use], split[use], split_cfg["gap_m"], split_cfg["gap_deg"])
        split[use] = sub
        out[head] = split
    return out


def extract_features(params, render_batch, poses: np.ndarray, batch: int, pooling: str, desc: str = None) -> np.ndarray:
    """Render `poses` in batches of `batch` (the last one padded, so one shape compiles) with
    render_batch(poses) -> (n, h, w, 3) uint8, and return their (N, F) features (efficientnet.features).
    With render_batch = the identity, `poses` may be images (N, h, w, 3) uint8."""
    feats = []
    for i in tqdm(range(0, len(poses), batch), desc=desc, disable=desc is None, unit="batch"):
        chunk = poses[i:i + batch]
        padded = np.concatenate([chunk, np.repeat(chunk[-1:], batch - len(chunk), axis=0)])
        feats.append(np.asarray(_features(params, render_batch(padded), pooling))[:len(chunk)])
    return np.concatenate(feats)


def collect_poses(b: Building, world, sizes: dict, jit_cfg: dict, seed: int, tol: Tolerances = Tolerances()):
    """All three protocols' poses, jittered and collision-free -> (poses (N, 3), protocol (N,))."""
    rng = np.random.default_rng(seed)
    sets = [
        jitter(prm_poses(b, sizes["prm_spacing"], sizes["circle_headings"], rng), jit_cfg["xy"], jit_cfg["yaw_deg"], rng),
        jitter(rrm_poses(b, sizes["rr_poses"], sizes["none_poses"], tol, rng), jit_cfg["xy"], jit_cfg["yaw_deg"], rng),
        srm_poses(b, sizes["srm_spacing"], sizes["srm_per_state"], tol, world.radius, rng, bool(sizes.get("srm_grid", False))),
    ]
    poses = np.concatenate(sets)
    protocol = np.concatenate([np.full(len(s), k) for k, s in enumerate(sets)])
    keep = np.array([world.free(p[:2]) for p in poses])
    return poses[keep], protocol[keep]


def label_poses(b: Building, poses: np.ndarray, tol: Tolerances = Tolerances()) -> dict:
    return {"prm": regions.semantic_region(b, poses[:, :2]),
            "rrm": regions.rotation_region(b, poses, tol),
            "srm": np.array([regions.pose_state(b, p, tol) for p in poses], np.int64)}


def meta_for(params, pooling: str, camera: dict, b: Building) -> dict:
    return {"network": efficientnet.fingerprint(efficientnet.network_of(params), pooling), "weights": efficientnet.weights_digest(params), "camera": camera,
            "names": {"prm": list(regions.prm_names(b)), "rrm": list(regions.rrm_names(b)), "srm": list(SRM_NAMES)}}


def save_dataset(path: str, arrays: dict, meta: dict) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    write_npz(path, dict(meta=np.array(json.dumps(meta)), **arrays))


def load_dataset(path: str, params=None, pooling: str = "mean") -> tuple:
    """-> (arrays dict, meta dict); with `params`, refuses features made by another network,
    other weights or another pooling."""
    if not os.path.isfile(path):
        raise UserError(f"{path}: feature cache not found (run `rsmp nav collect` first)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k != "meta"}
            meta = json.loads(str(z["meta"]))
    except Exception as err:  # noqa: BLE001 - zipfile, numpy and json raise many types for bad bytes
        raise UserError(f"{path}: not a nav feature cache ({type(err).__name__}: {err}); re-run `rsmp nav collect`") from None
    if params is not None and (meta.get("network") != efficientnet.fingerprint(efficientnet.network_of(params), pooling)
                               or meta.get("weights") != efficientnet.weights_digest(params)):
        raise UserError(f"{path}: features were made by another network ({meta.get('network')}, weights "
                        f"{meta.get('weights')}); re-run `rsmp nav collect`")
    return arrays, meta
