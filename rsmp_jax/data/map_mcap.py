"""Maps a robot can use: egocentric maps -> world-frame nav_msgs/OccupancyGrid and foxglove.Grid in an MCAP.

    write_maps_mcap(path, maps, poses, stamps, resolution, frame, observed=None, predicted=None)
    placement = read_placement("maps.npz", n)   # PLACEMENT keys of an .npz, or {}

One frame t gives, all stamped stamps[t] (ns) and placed in `frame` (the recording's world frame):
  /rsmp/pose                 geometry_msgs/msg/PoseStamped   the body's pose (x, y, yaw) = poses[t]
  /rsmp/input/occupancy      nav_msgs/msg/OccupancyGrid      the accumulated (partial) map
  /rsmp/input/grid           foxglove_msgs/msg/Grid          the same map's classes and colours
  /rsmp/prediction/occupancy nav_msgs/msg/OccupancyGrid      the predicted map (when `predicted` is given)
  /rsmp/prediction/grid      foxglove_msgs/msg/Grid          its classes, colours and confidence
Everything is ROS 2 CDR (the mcap-ros2-support writer; schemas in rsmp_jax.data.mcap_io), so ROS 2
tools and Foxglove (which reads foxglove_msgs/msg/Grid as its foxglove.Grid) open the file.

Layout. An egocentric map (H, W) has the body at cell (H // 2, W // 2), facing row 0, its left towards
column 0 (rsmp_jax.frames). Both messages store cells row-major with x along a row and y from row
to row, in a frame turned like the body: so grid[j, i] = ego[H - 1 - i, W - 1 - j] (`to_grid`), the
grid's x axis is the body's forward axis, its y axis the body's left, and its origin (the outer corner
of cell (0, 0)) is the body point ((H // 2 - H + 0.5) res, (W // 2 - W + 0.5) res), turned by the
pose's yaw into the world (`grid_origin`). Width = H cells along x, height = W cells along y.

Occupancy (`OCCUPANCY`, from the argmax class of each cell): free_space -> 0 (free); void (nothing,
or outside the building) -> -1 (unknown); every other class (walls and other structure, doors, which
may be closed, and all furniture) -> 100 (occupied). A cell the input never observed is -1 in the
input's grid whatever its argmax; the prediction fills every cell.

Grid cells (little-endian, cell_stride 9 bytes): "class" uint8 (the argmax class, 255 where the
input was not observed), "red", "green", "blue", "alpha" uint8 (rsmp_jax.classes.COLORS; alpha 0
where not observed, which Foxglove draws as clear), "confidence" float32 (the argmax class's
probability).
"""

import numpy as np

from rsmp_jax.classes import COLORS, FREE_SPACE, NUM_CLASSES, VOID
from rsmp_jax.data.mcap_io import _header, msgdef, schema_name
from rsmp_jax.errors import UserError
from rsmp_jax.files import atomic_path

TOPICS = {"pose": "/rsmp/pose", "input_occupancy": "/rsmp/input/occupancy", "input_grid": "/rsmp/input/grid",
          "prediction_occupancy": "/rsmp/prediction/occupancy", "prediction_grid": "/rsmp/prediction/grid"}
OCCUPANCY = np.full(NUM_CLASSES, 100, np.int8)
OCCUPANCY[FREE_SPACE], OCCUPANCY[VOID] = 0, -1
UNKNOWN, UNOBSERVED_CLASS = -1, 255
UINT8, FLOAT32 = 1, 7  # foxglove NumericType
GRID_FIELDS = [{"name": "class", "offset": 0, "type": UINT8}] + [
    {"name": name, "offset": 1 + i, "type": UINT8} for i, name in enumerate(("red", "green", "blue", "alpha"))] + [
    {"name": "confidence", "offset": 5, "type": FLOAT32}]
CELL_BYTES = 9
PLACEMENT = ("poses", "stamps", "resolution", "frame")  # what places maps in the world (npz keys)


def to_grid(ego: np.ndarray) -> np.ndarray:
    """(H, W, ...) egocentric -> (W, H, ...) in grid order: grid[j, i] = ego[H - 1 - i, W - 1 - j]."""
    return np.swapaxes(ego[::-1, ::-1], 0, 1)


def grid_origin(pose, shape: tuple, resolution: float) -> np.ndarray:
    """World (x, y, yaw) of the grid's origin corner for a map of `shape` (H, W) at body `pose` (x, y, yaw)."""
    x, y, yaw = (float(v) for v in pose)
    h, w = shape
    bx, by = (h // 2 - h + 0.5) * resolution, (w // 2 - w + 0.5) * resolution
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([x + c * bx - s * by, y + s * bx + c * by, yaw])


def occupancy(classes: np.ndarray, observed=None) -> np.ndarray:
    """(H, W) class ids (+ observed mask) -> (H, W) int8 in {-1, 0, 100} (OCCUPANCY; unobserved -1)."""
    values = OCCUPANCY[classes]
    return values if observed is None else np.where(observed, values, np.int8(UNKNOWN))


def grid_cells(probabilities: np.ndarray, observed=None) -> np.ndarray:
    """(H, W, C) probabilities (+ observed mask) -> (H, W, CELL_BYTES) uint8, the Grid's cell bytes."""
    classes = probabilities.argmax(axis=-1)
    seen = np.ones(classes.shape, bool) if observed is None else np.asarray(observed, bool)
    cells = np.zeros(classes.shape + (CELL_BYTES,), np.uint8)
    cells[..., 0] = np.where(seen, classes, UNOBSERVED_CLASS)
    cells[..., 1:4] = COLORS[classes] * seen[..., None]
    cells[..., 4] = 255 * seen
    confidence = np.take_along_axis(probabilities, classes[..., None], axis=-1).astype("<f4")
    cells[..., 5:9] = confidence.view(np.uint8)
    return cells


def _pose(x: float, y: float, yaw: float) -> dict:
    return {"position": {"x": x, "y": y, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": float(np.sin(yaw / 2)), "w": float(np.cos(yaw / 2))}}


def _messages(stamp: int, frame: str, origin, resolution: float, probabilities, observed) -> tuple:
    """(OccupancyGrid, Grid) dicts of one egocentric map (H, W, C)."""
    h, w = probabilities.shape[:2]
    header, pose = _header(stamp, frame), _pose(*origin)
    grid_occupancy = to_grid(occupancy(probabilities.argmax(axis=-1), observed))
    occupancy_grid = {"header": header, "info": {"map_load_time": header["stamp"], "resolution": float(resolution),
                                                 "width": h, "height": w, "origin": pose},
                      "data": grid_occupancy.ravel().tolist()}
    grid = {"timestamp": header["stamp"], "frame_id": frame, "pose": pose, "column_count": h,
            "cell_size": {"x": float(resolution), "y": float(resolution)}, "row_stride": h * CELL_BYTES,
            "cell_stride": CELL_BYTES, "fields": GRID_FIELDS,
            "data": to_grid(grid_cells(probabilities, observed)).tobytes()}
    return occupancy_grid, grid


def write_maps_mcap(path, maps, poses, stamps, resolution: float, frame: str, observed=None, predicted=None) -> None:
    """Write one MCAP (atomically): maps (T, H, W, C) input probabilities with observed (T, H, W) bool
    (None: every cell), poses (T, 3) world (x, y, yaw) of the body, stamps (T,) ns, resolution m/cell,
    frame the world frame id; predicted (T, H, W, C) probabilities or None."""
    from mcap_ros2.writer import Writer

    kinds = ("nav_msgs/OccupancyGrid", "foxglove_msgs/Grid", "geometry_msgs/PoseStamped")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as stream:
            writer = Writer(stream)
            schemas = dict(zip(kinds, (writer.register_msgdef(schema_name(k), msgdef(k)) for k in kinds)))
            occupancy_schema, grid_schema, pose_schema = (schemas[k] for k in kinds)
            for t in range(len(maps)):
                stamp = int(stamps[t])
                origin = grid_origin(poses[t], maps.shape[1:3], resolution)
                messages = [(TOPICS["pose"], pose_schema, {"header": _header(stamp, frame), "pose": _pose(*poses[t])})]
                layers = [("input", maps[t], None if observed is None else observed[t])]
                if predicted is not None:
                    layers.append(("prediction", predicted[t], None))
                for name, probabilities, seen in layers:
                    occupancy_grid, grid = _messages(stamp, frame, origin, resolution, probabilities, seen)
                    messages += [(TOPICS[f"{name}_occupancy"], occupancy_schema, occupancy_grid),
                                 (TOPICS[f"{name}_grid"], grid_schema, grid)]
                for topic, schema, message in messages:
                    writer.write_message(topic, schema, message, log_time=stamp, publish_time=stamp)
            writer.add_metadata("rsmp_maps", {"frame": frame, "resolution": str(resolution),
                                              "occupancy": "free_space 0, void -1, other classes 100, unobserved -1"})
            writer.finish()


def read_placement(path, n: int) -> dict:
    """{"poses" (n, 3), "stamps" (n,), "resolution" (), "frame" ()} of an .npz holding all four (`rsmp
    accumulate`'s maps.npz), checked; {} when it lacks any."""
    with np.load(path, allow_pickle=False) as npz:
        found = {k: npz[k] for k in PLACEMENT if k in npz.files}
    if len(found) < len(PLACEMENT):
        return {}
    poses, stamps, resolution = (np.asarray(found[k]) for k in ("poses", "stamps", "resolution"))
    if poses.shape != (n, 3) or not np.isfinite(poses).all():
        raise UserError(f"{path}: 'poses' must be ({n}, 3) finite (x, y, yaw), one per map, got {poses.shape}")
    if stamps.shape != (n,) or stamps.dtype.kind not in "iu":
        raise UserError(f"{path}: 'stamps' must be ({n},) integer ns, one per map, got {stamps.shape} {stamps.dtype}")
    if resolution.shape != () or not np.isfinite(resolution) or resolution <= 0:
        raise UserError(f"{path}: 'resolution' must be one positive number (m per cell), got {resolution!r}")
    if found["frame"].shape != () or found["frame"].dtype.kind != "U":
        raise UserError(f"{path}: 'frame' must be one string (the world frame's name), got {found['frame']!r}")
    return found
