"""Episodes as MCAP files with ROS 2 (CDR) encodings, readable by Foxglove and ROS 2 tools.

Topics (`Topics`, all configurable; see docs/recording.md):
  rgb          sensor_msgs/msg/Image       rgb8, frame camera_optical_frame
  depth        sensor_msgs/msg/Image       32FC1 metres along the optical axis, 0 = no return
                                           (a reader also takes 16UC1 millimetres; NaN/inf -> 0)
  semantic     sensor_msgs/msg/Image       mono8 class ids of rsmp_jax.classes (also 8UC1, 16UC1)
  camera_info  sensor_msgs/msg/CameraInfo  plumb_bob with zero distortion, K, P; one per frame
  pose         tf2_msgs/msg/TFMessage      world_frame -> body_frame (REP 103 body: x forward,
                                           y left, z up), one per frame; or geometry_msgs/msg/
                                           PoseStamped of the body in world_frame (both are read)
  tf_static    tf2_msgs/msg/TFMessage      body_frame -> camera_frame (optical: z forward, x right,
                                           y down), once
Every message of one frame carries the same header stamp (nanoseconds since the episode start).
The reader keys frames on the depth images and takes the other messages nearest in stamp within
`max_skew_s` (default 10 ms), so recordings of unsynchronised sensors read too. The file's
metadata "rsmp_episode" holds the seeds.

`write_episode(path, episode, topics)` writes atomically (rsmp_jax.files).
`iter_frames(path, topics, max_skew_s)` yields dicts (stamp int ns, rgb (h, w, 3) uint8, depth (h, w) float32,
semantic (h, w) uint8, pose (3,) float64 world (x, y, yaw), intrinsics (3, 3)) in stamp order;
`read_episode(path, topics, max_skew_s)` rebuilds an Episode; `scene_seed(path)` reads the metadata
only. Bad input (not MCAP, truncated, a missing
topic, two messages of one topic with the same header stamp, an image whose size or encoding does
not match its CameraInfo) raises UserError naming the file and the problem.
"""

import os
from dataclasses import dataclass

import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.files import atomic_path
from rsmp_jax.sim.episode import Episode

_SEP = "=" * 80 + "\n"
_DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "sensor_msgs/Image": ("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
                          "uint8 is_bigendian\nuint32 step\nuint8[] data\n"),
    "sensor_msgs/RegionOfInterest": "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
    "sensor_msgs/CameraInfo": ("std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
                               "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
                               "uint32 binning_y\nsensor_msgs/RegionOfInterest roi\n"),
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    "geometry_msgs/TransformStamped": ("std_msgs/Header header\nstring child_frame_id\n"
                                       "geometry_msgs/Transform transform\n"),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    # the maps `rsmp predict` / `rsmp accumulate --out X.mcap` write (rsmp_jax.data.map_mcap)
    "nav_msgs/MapMetaData": ("builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n"
                             "uint32 height\ngeometry_msgs/Pose origin\n"),
    "nav_msgs/OccupancyGrid": "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data\n",
    "foxglove_msgs/Vector2": "float64 x\nfloat64 y\n",
    "foxglove_msgs/PackedElementField": ("uint8 UNKNOWN=0\nuint8 UINT8=1\nuint8 INT8=2\nuint8 UINT16=3\n"
                                         "uint8 INT16=4\nuint8 UINT32=5\nuint8 INT32=6\nuint8 FLOAT32=7\n"
                                         "uint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 type\n"),
    "foxglove_msgs/Grid": ("builtin_interfaces/Time timestamp\nstring frame_id\ngeometry_msgs/Pose pose\n"
                           "uint32 column_count\nfoxglove_msgs/Vector2 cell_size\nuint32 row_stride\n"
                           "uint32 cell_stride\nfoxglove_msgs/PackedElementField[] fields\nuint8[] data\n"),
}


def _dependencies(name: str) -> list:
    """The message types `name` uses, directly or not, depth first (repeats included)."""
    kinds = [line.split()[0].split("[")[0] for line in _DEFS[name].splitlines() if "=" not in line]
    return [dep for kind in kinds if "/" in kind for dep in (kind, *_dependencies(kind))]


def msgdef(name: str) -> str:
    """The ROS 2 .msg text of `name` with its dependencies, as MCAP's ros2msg schema encoding wants."""
    return _DEFS[name] + "".join(f"{_SEP}MSG: {dep}\n{_DEFS[dep]}" for dep in dict.fromkeys(_dependencies(name)))


def schema_name(name: str) -> str:
    package, message = name.split("/")
    return f"{package}/msg/{message}"


@dataclass(frozen=True)
class Topics:
    rgb: str = "/camera/color/image_raw"
    depth: str = "/camera/depth/image_raw"
    semantic: str = "/camera/semantic/image_raw"
    camera_info: str = "/camera/camera_info"
    pose: str = "/tf"
    tf_static: str = "/tf_static"
    world_frame: str = "map"
    body_frame: str = "base_link"
    camera_frame: str = "camera_optical_frame"


# ---------------------------------------------------------------- rotations
def quaternion_from_matrix(m: np.ndarray) -> np.ndarray:
    """3x3 rotation -> (x, y, z, w)."""
    w = np.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return np.array([x, y, z, w])


def matrix_from_quaternion(q) -> np.ndarray:
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


# ---------------------------------------------------------------- writing
def _header(stamp: int, frame: str) -> dict:
    return {"stamp": {"sec": int(stamp // 1_000_000_000), "nanosec": int(stamp % 1_000_000_000)}, "frame_id": frame}


def _image(stamp, frame, array, encoding, bytes_per_pixel):
    h, w = array.shape[:2]
    return {"header": _header(stamp, frame), "height": h, "width": w, "encoding": encoding,
            "is_bigendian": 0, "step": w * bytes_per_pixel, "data": np.ascontiguousarray(array).tobytes()}


def _transform(stamp, parent, child, rotation, translation):
    q = quaternion_from_matrix(rotation)
    return {"header": _header(stamp, parent), "child_frame_id": child,
            "transform": {"translation": dict(zip("xyz", map(float, translation))),
                          "rotation": dict(zip("xyzw", map(float, q)))}}


def write_episode(path: str, episode, topics: Topics = Topics(), pose_message: str = "tf") -> None:
    """pose_message: "tf" (tf2_msgs/TFMessage) or "pose_stamped" (geometry_msgs/PoseStamped) on topics.pose."""
    if pose_message not in ("tf", "pose_stamped"):
        raise ValueError(f"pose_message must be 'tf' or 'pose_stamped', got {pose_message!r}")
    from mcap_ros2.writer import Writer

    with atomic_path(path) as tmp:
        with open(tmp, "wb") as stream:
            writer = Writer(stream)
            schemas = {name: writer.register_msgdef(schema_name(name), msgdef(name))
                       for name in ("sensor_msgs/Image", "sensor_msgs/CameraInfo", "tf2_msgs/TFMessage",
                                    "geometry_msgs/PoseStamped")}
            image, info, tf = schemas["sensor_msgs/Image"], schemas["sensor_msgs/CameraInfo"], schemas["tf2_msgs/TFMessage"]
            ext = episode.cam_to_body
            writer.write_message(topics.tf_static, tf, {"transforms": [_transform(
                0, topics.body_frame, topics.camera_frame, ext[:3, :3], ext[:3, 3])]}, log_time=0, publish_time=0)
            k = episode.intrinsics
            h, w = episode.depth.shape[1:]
            p = np.concatenate([k, np.zeros((3, 1))], axis=1)
            for t in range(episode.steps):
                stamp = int(episode.stamps[t])
                x, y, yaw = episode.poses[t]
                c, s = np.cos(yaw), np.sin(yaw)
                camera_info = {"header": _header(stamp, topics.camera_frame), "height": h, "width": w,
                               "distortion_model": "plumb_bob", "d": [0.0] * 5, "k": k.ravel().tolist(),
                               "r": np.eye(3).ravel().tolist(), "p": p.ravel().tolist(), "binning_x": 0,
                               "binning_y": 0, "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0,
                                                       "do_rectify": False}}
                messages = (
                    (topics.camera_info, info, camera_info),
                    (topics.rgb, image, _image(stamp, topics.camera_frame, episode.rgb[t], "rgb8", 3)),
                    (topics.depth, image, _image(stamp, topics.camera_frame, episode.depth[t].astype("<f4"), "32FC1", 4)),
                    (topics.semantic, image, _image(stamp, topics.camera_frame, episode.semantic[t], "mono8", 1)),
                )
                body = _transform(stamp, topics.world_frame, topics.body_frame,
                                  np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), (x, y, 0.0))
                if pose_message == "tf":
                    messages += ((topics.pose, tf, {"transforms": [body]}),)
                else:
                    pose = {"position": body["transform"]["translation"], "orientation": body["transform"]["rotation"]}
                    messages += ((topics.pose, schemas["geometry_msgs/PoseStamped"],
                                  {"header": body["header"], "pose": pose}),)
                for topic, schema, message in messages:
                    writer.write_message(topic, schema, message, log_time=stamp, publish_time=stamp)
            writer.add_metadata("rsmp_episode", {"scene_seed": str(episode.scene_seed),
                                                 "episode_seed": str(episode.episode_seed)})
            writer.finish()


# ---------------------------------------------------------------- reading
_IMAGE_DTYPES = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "32FC1": (np.float32, 1), "16UC1": (np.uint16, 1),
                 "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1), "mono16": (np.uint16, 1)}
_ACCEPTED = {"rgb": ("rgb8", "bgr8"), "depth": ("32FC1", "16UC1"), "semantic": ("mono8", "8UC1", "16UC1", "mono16")}


def _decode_image(path, topic, msg, kind, info):
    where = f"{path}: topic {topic} at stamp {_stamp(msg.header)}"
    if msg.encoding not in _ACCEPTED[kind]:
        raise UserError(f"{where}: encoding {msg.encoding!r}, expected one of {', '.join(_ACCEPTED[kind])}")
    if (msg.height, msg.width) != (info.height, info.width):
        raise UserError(f"{where}: image is {msg.width}x{msg.height} but CameraInfo says {info.width}x{info.height}")
    dtype, channels = _IMAGE_DTYPES[msg.encoding]
    itemsize = np.dtype(dtype).itemsize
    row = msg.width * channels * itemsize
    data = bytes(msg.data)
    if msg.step < row or len(data) < msg.step * msg.height:
        raise UserError(f"{where}: {len(data)} bytes (step {msg.step}) do not hold a "
                        f"{msg.width}x{msg.height} {msg.encoding} image")
    rows = np.frombuffer(data, np.uint8)[:msg.step * msg.height].reshape(msg.height, msg.step)[:, :row]
    order = ">" if msg.is_bigendian else "<"
    array = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(order) if itemsize > 1 else dtype)
    array = array.reshape(msg.height, msg.width, channels) if channels > 1 else array.reshape(msg.height, msg.width)
    if kind == "rgb":
        return array[..., ::-1].copy() if msg.encoding == "bgr8" else array.copy()
    if kind == "depth":
        depth = array.astype(np.float32) / (1000.0 if msg.encoding == "16UC1" else 1.0)
        return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    if array.max(initial=0) > 255:
        raise UserError(f"{where}: semantic class id {int(array.max())} does not fit the class table")
    return array.astype(np.uint8)


def _stamp(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _yaw(rotation) -> float:
    m = matrix_from_quaternion([rotation.x, rotation.y, rotation.z, rotation.w])
    return float(np.arctan2(m[1, 0], m[0, 0]))


def _messages(path, topic_list):
    """Decoded (topic, schema name, message) in file order; any MCAP failure -> UserError."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    if not os.path.isfile(path):
        raise UserError(f"{path}: no such file")
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            present = topic_types(summary) if summary else None
            if present is not None:
                missing = [t for t in topic_list if t not in present]
                if missing:
                    listing = "; ".join(f"{t} ({kind})" for t, kind in sorted(present.items())) or "none"
                    raise UserError(f"{path}: missing topic {', '.join(missing)} (the file's topics: {listing}; "
                                    "name yours with --depth-topic, --pose-topic, ...)")
            for schema, channel, message, decoded in reader.iter_decoded_messages(topics=list(topic_list)):
                yield channel.topic, schema.name, decoded
    except UserError:
        raise
    except Exception as err:  # the mcap library raises many types for bad bytes
        raise UserError(f"{path}: not a readable MCAP file ({type(err).__name__}: {err})") from None


def topic_types(summary) -> dict:
    """{topic: message type} of an MCAP summary's channels (type "?" where a channel has no schema)."""
    names = {i: schema.name for i, schema in summary.schemas.items()}
    return {channel.topic: names.get(channel.schema_id, "?") for channel in summary.channels.values()}


def scene_seed(path) -> int:
    """The scene seed a recording's metadata names (-1 when it names none), without reading its frames."""
    if not os.path.isfile(path):
        raise UserError(f"{path}: no such file")
    try:
        return int(_metadata(path).get("scene_seed", -1))
    except ValueError as err:
        raise UserError(f"{path}: metadata rsmp_episode holds a bad scene seed ({err})") from None


def _metadata(path) -> dict:
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as stream:
            for record in make_reader(stream).iter_metadata():
                if record.name == "rsmp_episode":
                    return dict(record.metadata)
    except Exception as err:
        raise UserError(f"{path}: not a readable MCAP file ({type(err).__name__}: {err})") from None
    return {}


def _nearest(stamps: np.ndarray, stamp: int, max_skew_ns: int):
    """Index of the stamp nearest to `stamp` in sorted `stamps`, or None if none is within max_skew_ns."""
    i = int(np.searchsorted(stamps, stamp))
    best = min((j for j in (i - 1, i) if 0 <= j < len(stamps)), key=lambda j: abs(int(stamps[j]) - stamp), default=None)
    return best if best is not None and abs(int(stamps[best]) - stamp) <= max_skew_ns else None


def iter_frames(path: str, topics: Topics = Topics(), max_skew_s: float = 0.01):
    """Frames keyed on the depth images: each takes the rgb, semantic, CameraInfo and pose
    messages nearest in header stamp, within max_skew_s seconds; a depth image lacking any of them
    is a UserError naming the file, the depth message's index and stamp, and what is missing."""
    names = {"rgb": topics.rgb, "depth": topics.depth, "semantic": topics.semantic}
    by_kind = {kind: {} for kind in (*names, "info", "pose")}
    extrinsics = None

    def put(kind, topic, header, value):
        stamp = _stamp(header)
        if stamp in by_kind[kind]:
            raise UserError(f"{path}: topic {topic}: two messages with header stamp {stamp} ns (a repeated "
                            "frame?); every frame needs its own stamp")
        by_kind[kind][stamp] = value

    for topic, schema, msg in _messages(path, [topics.camera_info, topics.pose, topics.tf_static, *names.values()]):
        if topic == topics.tf_static:
            for tr in msg.transforms:
                if tr.header.frame_id == topics.body_frame and tr.child_frame_id == topics.camera_frame:
                    extrinsics = tr.transform
        elif topic == topics.camera_info:
            put("info", topic, msg.header, msg)
        elif topic == topics.pose:
            if schema.endswith("PoseStamped"):
                if msg.header.frame_id == topics.world_frame:
                    put("pose", topic, msg.header, (msg.pose.position, msg.pose.orientation))
            else:
                for tr in msg.transforms:
                    if tr.header.frame_id == topics.world_frame and tr.child_frame_id == topics.body_frame:
                        put("pose", topic, tr.header, (tr.transform.translation, tr.transform.rotation))
        else:
            put(next(k for k, t in names.items() if t == topic), topic, msg.header, msg)
    if extrinsics is None:
        raise UserError(f"{path}: topic {topics.tf_static} has no transform {topics.body_frame} -> {topics.camera_frame}")
    cam_to_body = _extrinsics_matrix(extrinsics)
    stamps = {kind: np.array(sorted(v), np.int64) for kind, v in by_kind.items()}
    skew = int(round(max_skew_s * 1e9))
    frames = []
    topic_of = {**names, "info": topics.camera_info, "pose": topics.pose}
    for index, stamp in enumerate(stamps["depth"]):
        match = {kind: _nearest(stamps[kind], int(stamp), skew) for kind in ("rgb", "semantic", "info", "pose")}
        missing = [topic_of[kind] for kind, i in match.items() if i is None]
        if missing:
            raise UserError(f"{path}: depth message {index} (stamp {int(stamp)} ns) has no message on "
                            f"{', '.join(missing)} within {max_skew_s * 1000:g} ms")
        parts = {kind: by_kind[kind][int(stamps[kind][i])] for kind, i in match.items()}
        parts["depth"] = by_kind["depth"][int(stamp)]
        cam = parts["info"]
        position, orientation = parts["pose"]
        _check_upright(path, topics, int(stamps["pose"][match["pose"]]), orientation)
        frames.append({"stamp": int(stamp),
                       **{kind: _decode_image(path, names[kind], parts[kind], kind, cam) for kind in names},
                       "pose": np.array([position.x, position.y, _yaw(orientation)]),
                       "intrinsics": np.array(cam.k, float).reshape(3, 3), "cam_to_body": cam_to_body})
    if not frames:
        raise UserError(f"{path}: topic {topics.depth} has no messages")
    yield from frames


MAX_TILT_DEG = 45.0  # a body frame tilted further from z-up is no robot's base on a floor


def _check_upright(path, topics: Topics, stamp: int, rotation) -> None:
    """Refuse a pose whose z axis is not up: the camera's optical frame (z forward) given as the body
    turns the map by -90 degrees and smears it (issue 34)."""
    z_up = matrix_from_quaternion([rotation.x, rotation.y, rotation.z, rotation.w])[2, 2]
    tilt = float(np.degrees(np.arccos(np.clip(z_up, -1.0, 1.0))))
    if tilt > MAX_TILT_DEG:
        raise UserError(f"{path}: topic {topics.pose} at stamp {stamp} ns: the pose of {topics.body_frame} in "
                        f"{topics.world_frame} has its z axis {tilt:.0f} degrees from vertical, so it is not a "
                        "body frame (REP 103: x forward, z up) but likely the camera's optical frame (z forward); "
                        "give the robot base's pose (--pose-topic, --body-frame, e.g. base_link) and the camera "
                        f"as its child on {topics.tf_static}")


def _extrinsics_matrix(transform) -> np.ndarray:
    m = np.eye(4)
    r = transform.rotation
    m[:3, :3] = matrix_from_quaternion([r.x, r.y, r.z, r.w])
    m[:3, 3] = [transform.translation.x, transform.translation.y, transform.translation.z]
    return m


def read_episode(path: str, topics: Topics = Topics(), max_skew_s: float = 0.01):
    frames = list(iter_frames(path, topics, max_skew_s))
    shapes = {f["depth"].shape for f in frames}
    if len(shapes) > 1:
        raise UserError(f"{path}: image sizes change within the recording ({sorted(shapes)})")
    meta = _metadata(path)
    stamps = np.array([f["stamp"] for f in frames], np.int64)
    return Episode(rgb=np.stack([f["rgb"] for f in frames]), depth=np.stack([f["depth"] for f in frames]),
                   semantic=np.stack([f["semantic"] for f in frames]), intrinsics=frames[0]["intrinsics"],
                   cam_to_body=frames[0]["cam_to_body"], poses=np.stack([f["pose"] for f in frames]),
                   stamps=stamps - stamps[0], scene_seed=int(meta.get("scene_seed", -1)),
                   episode_seed=int(meta.get("episode_seed", -1)))
