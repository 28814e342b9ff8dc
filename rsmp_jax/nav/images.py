"""A user's own images: folder-per-class training sets and the inputs of `rsmp nav predict`.

    sets = image_folder(root, size)      # {head: (images (N, h, w, 3) uint8, labels (N,), class names, paths)}
    names, images = read_inputs(path, size)   # an image file, a folder of images, or a recording (.mcap)

A training folder holds one sub-folder per head (`prm`, `rrm`, `srm`, any of them) with one
sub-folder per class (the paper's form: "images at the same pose state are put together"):

    DIR/prm/corridor/*.png   DIR/prm/office_aisle_a/*.jpg ...   DIR/srm/PLOR/*.png ...

Class names are the folder names, in sorted order. Any image size is read (PNG, JPEG, BMP, WebP)
and resized (area interpolation) to `size` = (width, height), the features' input. A recording is
an MCAP file of this project's recording format (rsmp_jax/data/mcap_io.py): its RGB frames are the
sensor_msgs/Image messages (rgb8 or bgr8) on `topic` (default /camera/color/image_raw).
"""

import os

import numpy as np

from rsmp_jax.checks import check_input_file
from rsmp_jax.errors import UserError

HEADS = ("prm", "rrm", "srm")
EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".webp")
RGB_TOPIC = "/camera/color/image_raw"


def read_image(path: str, size: tuple) -> np.ndarray:
    """An image file -> (height, width, 3) uint8 RGB resized to size = (width, height)."""
    import cv2

    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise UserError(f"{path}: not a readable image")
    return _resize(bgr[..., ::-1], size)


def _resize(rgb: np.ndarray, size: tuple) -> np.ndarray:
    import cv2

    return np.ascontiguousarray(cv2.resize(np.ascontiguousarray(rgb), tuple(size), interpolation=cv2.INTER_AREA))


def _image_files(folder: str) -> list:
    return sorted(os.path.join(folder, f) for f in os.listdir(folder) if f.lower().endswith(EXTENSIONS))


def image_folder(root: str, size: tuple) -> dict:
    """root/<head>/<class>/<image> -> {head: (images, labels, class names, paths)} for each head
    folder present; a head folder without class folders of images is a UserError."""
    if not os.path.isdir(root):
        raise UserError(f"{root}: no such image folder")
    out = {}
    for head in HEADS:
        folder = os.path.join(root, head)
        if not os.path.isdir(folder):
            continue
        names = sorted(d for d in os.listdir(folder) if os.path.isdir(os.path.join(folder, d)))
        files = [(k, p) for k, name in enumerate(names) for p in _image_files(os.path.join(folder, name))]
        if len(names) < 2 or not files:
            raise UserError(f"{folder}: needs at least two class folders holding images (found {names})")
        out[head] = (np.stack([read_image(p, size) for _, p in files]), np.array([k for k, _ in files]), names,
                     [p for _, p in files])
    if not out:
        raise UserError(f"{root}: no head folder ({', '.join(HEADS)}) with class folders of images")
    return out


def mcap_frames(path: str, size: tuple, topic: str = RGB_TOPIC) -> tuple:
    """The RGB frames of a recording -> (["<file>@<stamp ns>", ...], (N, h, w, 3) uint8)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    names, frames = [], []
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, _, _, msg in reader.iter_decoded_messages(topics=[topic]):
                if msg.encoding not in ("rgb8", "bgr8"):
                    raise UserError(f"{path}: topic {topic} has encoding {msg.encoding!r}, expected rgb8 or bgr8")
                rows = np.frombuffer(bytes(msg.data), np.uint8)[:msg.step * msg.height].reshape(msg.height, msg.step)
                rgb = rows[:, :3 * msg.width].reshape(msg.height, msg.width, 3)
                frames.append(_resize(rgb[..., ::-1] if msg.encoding == "bgr8" else rgb, size))
                names.append(f"{os.path.basename(path)}@{int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)}")
    except UserError:
        raise
    except Exception as err:  # the mcap library raises many types for bad bytes
        raise UserError(f"{path}: not a readable MCAP file ({type(err).__name__}: {err})") from None
    if not frames:
        raise UserError(f"{path}: no images on topic {topic}")
    return names, np.stack(frames)


def read_inputs(path: str, size: tuple, topic: str = RGB_TOPIC) -> tuple:
    """An image, a folder of images or an .mcap recording -> (names, (N, h, w, 3) uint8 images)."""
    if os.path.isdir(path):
        files = _image_files(path)
        if not files:
            raise UserError(f"{path}: no images ({', '.join(EXTENSIONS)}) in the folder")
        return files, np.stack([read_image(f, size) for f in files])
    if path.lower().endswith(".mcap"):
        return mcap_frames(path, size, topic)
    check_input_file(path, f"an image ({', '.join(EXTENSIONS)}), a folder of images or an .mcap recording")
    return [path], read_image(path, size)[None]
