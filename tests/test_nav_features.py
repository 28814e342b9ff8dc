"""The torch-free weight reader and the JAX EfficientNet-Lite0 and Lite2 (rsmp_jax/nav/torch_weights.py, efficientnet.py)."""

import collections
import io
import os
import pickle
import struct
import sys
import types

import cv2
import jax
import numpy as np
import pytest

from rsmp_jax.errors import UserError
from rsmp_jax.nav import collect, efficientnet, experiment, torch_weights

FIXTURE = os.path.join(os.path.dirname(__file__), "fixtures", "nav_efficientnet_lite0_features.npz")


@pytest.fixture(scope="module")
def state():
    return torch_weights.read_state_dict(efficientnet.default_weights_path())


@pytest.fixture(scope="module")
def params(state):
    return efficientnet.params_from_state_dict(state)


@pytest.fixture(scope="module")
def features_224():
    return jax.jit(efficientnet.features)


def test_state_dict_layout(state):
    assert len(state) == 296
    assert state["_conv_stem.weight"].shape == (32, 3, 3, 3) and state["_conv_stem.weight"].dtype == np.float32
    assert state["_fc.weight"].shape == (1000, 1280)
    assert state["_bn0.num_batches_tracked"].dtype == np.int64
    # 16 MBConv blocks with the Lite0 kernel sizes, stage by stage
    kernels = [state[f"_blocks.{i}._depthwise_conv.weight"].shape[-1] for i in range(16)]
    assert kernels == [k for k, *_ in efficientnet.block_specs()]
    assert not any("_se_" in name for name in state)  # lite: no squeeze-and-excitation


def test_lite2_reads_its_weights_and_names_itself():
    """Lite2 (a scaled Lite0, its own pip package): the state dict's blocks are the table's, the
    params name their network, the ImageNet head still sees a uniform and a tie (Grace Hopper; at
    224 x 224 Lite2 ranks suit, Windsor tie, bow tie, military uniform), and `layout` / `layout4`
    have its strip widths, `layout` the first columns of `layout4` (pooled_view)."""
    params = efficientnet.load_params(None, "lite2")
    assert efficientnet.network_of(params) == "lite2"
    for (k, s, e, cin, cout), name in zip(efficientnet.block_specs("lite2"), sorted(params["blocks"])):
        assert params["blocks"][name]["depthwise"]["w"].shape == (k, k, 1, cin * e)
        assert params["blocks"][name]["project"]["w"].shape == (1, 1, cin * e, cout)
    top5 = set(np.argsort(-_grace_hopper_probs(params))[:5].tolist())
    assert 652 in top5 and {834, 906, 457} & top5  # military uniform; suit, Windsor tie, bow tie
    c = efficientnet.strip_channels("lite2")
    x = np.random.default_rng(0).integers(0, 256, (1, 64, 96, 3), dtype=np.uint8)
    layout4 = np.asarray(efficientnet.features(params, x, "layout4"))
    assert layout4.shape == (1, 2560 + (6 + 4) * c[16] + (12 + 8) * c[8] + (24 + 16) * c[4])
    np.testing.assert_allclose(experiment.pooled_view(layout4, "layout4", "layout", (96, 64), "lite2"),
                               np.asarray(efficientnet.features(params, x, "layout")), rtol=1e-5, atol=1e-6)


def test_weights_of_another_network_are_refused():
    with pytest.raises(UserError, match="more MBConv blocks than EfficientNet-Lite0"):
        efficientnet.load_params(efficientnet.default_weights_path("lite2"), "lite0")
    with pytest.raises(UserError, match="Lite2 needs"):
        efficientnet.load_params(efficientnet.default_weights_path("lite0"), "lite2")
    with pytest.raises(UserError, match="unknown feature network 'lite7'"):
        efficientnet.load_params(None, "lite7")


def _same_conv_reference(x, w, stride):
    """Slow TF-'SAME' convolution in numpy: x (H, W, Ci), w (k, k, Ci, Co)."""
    k = w.shape[0]
    h = x.shape[0]
    out = -(-h // stride)
    pad = max((out - 1) * stride + k - h, 0)
    xp = np.pad(x, ((pad // 2, pad - pad // 2), (pad // 2, pad - pad // 2), (0, 0)))
    y = np.zeros((out, out, w.shape[3]))
    for i in range(out):
        for j in range(out):
            patch = xp[i * stride:i * stride + k, j * stride:j * stride + k]
            y[i, j] = np.einsum("abc,abcd->d", patch, w)
    return y


def test_folded_stem_equals_conv_then_batch_norm(state, params):
    x = np.random.default_rng(0).uniform(-1, 1, (1, 9, 9, 3)).astype(np.float32)
    w = np.transpose(state["_conv_stem.weight"], (2, 3, 1, 0))
    raw = _same_conv_reference(x[0], w, 2)
    g, b = state["_bn0.weight"], state["_bn0.bias"]
    m, v = state["_bn0.running_mean"], state["_bn0.running_var"]
    want = (raw - m) / np.sqrt(v + efficientnet.BN_EPS) * g + b
    got = np.asarray(efficientnet._conv(x, params["stem"], stride=2))[0]
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("k, stride, size", [(3, 1, 7), (5, 2, 9)])
def test_depthwise_equals_grouped_convolution(k, stride, size):
    rng = np.random.default_rng(k + stride)
    x = rng.normal(size=(2, size, size, 6)).astype(np.float32)
    conv = {"w": rng.normal(size=(k, k, 1, 6)).astype(np.float32), "b": rng.normal(size=6).astype(np.float32)}
    want = jax.lax.conv_general_dilated(x, conv["w"], (stride, stride), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"),
                                        feature_group_count=6) + conv["b"]
    np.testing.assert_allclose(np.asarray(efficientnet.depthwise(x, conv, stride)), np.asarray(want), rtol=1e-5, atol=1e-5)


def test_fixed_input_matches_stored_features(params, features_224):
    ref = np.load(FIXTURE, allow_pickle=False)
    x = np.random.default_rng(int(ref["input_seed"])).integers(0, 256, tuple(ref["input_shape"]), dtype=np.uint8)
    got = np.asarray(features_224(params, x))
    assert got.shape == (1, efficientnet.FEATURE_DIM) and efficientnet.network_of(params) == "lite0"
    np.testing.assert_allclose(got, ref["features"], rtol=1e-4, atol=1e-4)
    # the poolings of the same maps against numpy: halves of the 7 x 7 head (columns 0-3 and
    # 3-6), then column and row means of the 14 x 14 (stride 16) and 28 x 28 (stride 8) maps
    maps = {k: np.asarray(v) for k, v in jax.jit(efficientnet.feature_maps)(params, x).items()}
    assert maps[8].shape == (1, 28, 28, 40) and maps[16].shape == (1, 14, 14, 112) and maps[32].shape == (1, 7, 7, 1280)
    halves = np.concatenate([maps[32][:, :, :4].mean((1, 2)), maps[32][:, :, 3:].mean((1, 2))], -1)
    strips = lambda m: np.concatenate([m.mean(1).reshape(1, -1), m.mean(2).reshape(1, -1)], -1)
    layout = np.asarray(collect._features(params, x, "layout"))
    assert layout.shape == (1, 2560 + 28 * 112 + 56 * 40)
    np.testing.assert_allclose(layout, np.concatenate([halves, strips(maps[16]), strips(maps[8])], -1), rtol=1e-4, atol=1e-5)
    layout4 = np.asarray(collect._features(params, x, "layout4"))
    assert maps[4].shape == (1, 56, 56, 24) and layout4.shape == (1, layout.shape[1] + 112 * 24)
    np.testing.assert_allclose(layout4, np.concatenate([layout, strips(maps[4])], -1), rtol=1e-4, atol=1e-5)
    # a layout4 cache holds the layout features (experiment.pooled_view; cache_features in a config)
    np.testing.assert_allclose(experiment.pooled_view(layout4, "layout4", "layout", (224, 224)), layout, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(maps[32].mean((1, 2)), ref["features"], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("network", ["lite0", "lite2"])
def test_jax_network_equals_a_torch_forward_where_torch_is_installed(network, features_224):
    """An independent forward pass in torch (its own loader, F.conv2d with groups for the
    depthwise layers, batch norm unfolded) on the original state dict, on the stored fixture's input:
    JAX, torch and the fixture agree. Torch is never a runtime dependency: the dev-only extra
    `pip install -e '.[torch-check]'` (torch 2.13.0) enables it; skipped elsewhere. `-s` prints the
    measured differences (experiments/results/nav/torch_crosscheck.md)."""
    torch = pytest.importorskip("torch")
    import torch.nn.functional as F

    params = efficientnet.load_params(None, network)
    sd = torch.load(efficientnet.default_weights_path(network), map_location="cpu", weights_only=True)

    def conv(x, name, stride, groups=1):  # TF "SAME": the odd pixel of padding goes after
        w = sd[f"{name}.weight"]
        k, size = w.shape[-1], x.shape[-1]
        pad = max((-(-size // stride) - 1) * stride + k - size, 0)
        return F.conv2d(F.pad(x, (pad // 2, pad - pad // 2, pad // 2, pad - pad // 2)), w, stride=stride, groups=groups)

    def bn(x, name):
        return F.batch_norm(x, sd[f"{name}.running_mean"], sd[f"{name}.running_var"], sd[f"{name}.weight"],
                            sd[f"{name}.bias"], training=False, eps=efficientnet.BN_EPS)

    ref = np.load(FIXTURE, allow_pickle=False)
    x = np.random.default_rng(int(ref["input_seed"])).integers(0, 256, tuple(ref["input_shape"]), dtype=np.uint8)
    y = F.relu6(bn(conv((torch.from_numpy(x).float().permute(0, 3, 1, 2) - 127.0) / 128.0, "_conv_stem", 2), "_bn0"))
    for i, (k, s, e, cin, cout) in enumerate(efficientnet.block_specs(network)):
        pre, inputs = f"_blocks.{i}", y
        if e != 1:
            y = F.relu6(bn(conv(y, f"{pre}._expand_conv", 1), f"{pre}._bn0"))
        y = F.relu6(bn(conv(y, f"{pre}._depthwise_conv", s, groups=y.shape[1]), f"{pre}._bn1"))
        y = bn(conv(y, f"{pre}._project_conv", 1), f"{pre}._bn2")
        if s == 1 and cin == cout:
            y = y + inputs
    want = F.relu6(bn(conv(y, "_conv_head", 1), "_bn1")).mean((2, 3)).numpy()
    got = np.asarray(features_224(params, x))
    print(f"\n{network}, torch {torch.__version__}: max |jax - torch| = {np.abs(got - want).max():.3g}, max |feature| = "
          f"{np.abs(want).max():.3g}" + (f", max |fixture - torch| = {np.abs(ref['features'] - want).max():.3g}" if network == "lite0" else ""))
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)  # measured: 8.8e-6 at most (lite0, lite2; torch 2.13.0, CPU)
    if network == "lite0":  # the stored fixture is Lite0's
        np.testing.assert_allclose(ref["features"], want, rtol=1e-4, atol=1e-4)


def _grace_hopper_probs(params, features=efficientnet.features):
    """(1000,) ImageNet probabilities of matplotlib's grace_hopper.jpg, centre crop at 224 x 224."""
    import matplotlib.cbook

    path = matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)
    img = cv2.imread(str(path))[:, :, ::-1]
    h, w = img.shape[:2]
    s = min(h, w)
    crop = img[(h - s) // 2:(h - s) // 2 + s, (w - s) // 2:(w - s) // 2 + s]
    x = cv2.resize(crop, (224, 224), interpolation=cv2.INTER_AREA)[None]
    return np.asarray(jax.nn.softmax(efficientnet.imagenet_logits(params, features(params, x))))[0]


def test_imagenet_class_of_a_classic_test_image(params, features_224):
    """Grace Hopper (matplotlib's sample image) is "military uniform" (652) for ImageNet networks."""
    probs = _grace_hopper_probs(params, features_224)
    assert int(np.argmax(probs)) == 652 and probs[652] > 0.2
    assert {667, 834, 906, 457} & set(np.argsort(-probs)[1:6].tolist())  # mortarboard, suit, Windsor tie, bow tie


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_unpickler_refuses_globals_outside_its_allow_list(tmp_path):
    bad = tmp_path / "evil.pth"
    with open(bad, "wb") as f:
        for obj in (torch_weights.LEGACY_MAGIC, torch_weights.LEGACY_PROTOCOL, {"little_endian": True}):
            pickle.dump(obj, f, protocol=2)
        pickle.dump({"w": _Evil()}, f, protocol=2)
    with pytest.raises(UserError, match="refusing to unpickle (posix|os|nt).system"):
        torch_weights.read_state_dict(str(bad))
    with pytest.raises(UserError, match="refusing"):
        torch_weights.RestrictedUnpickler(io.BytesIO(pickle.dumps(print)), "x").load()


def test_missing_truncated_and_foreign_files(tmp_path):
    with pytest.raises(UserError, match="not found"):
        efficientnet.load_params(str(tmp_path / "none.pth"))
    data = open(efficientnet.default_weights_path(), "rb").read()
    cut = tmp_path / "cut.pth"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(UserError, match="truncated|corrupt"):
        torch_weights.read_state_dict(str(cut))
    head = tmp_path / "head.pth"
    head.write_bytes(data[:5000])
    with pytest.raises(UserError, match="corrupt"):
        torch_weights.read_state_dict(str(head))
    zipped = tmp_path / "zip.pth"
    zipped.write_bytes(b"PK\x03\x04" + bytes(100))
    with pytest.raises(UserError, match="zip-format"):
        torch_weights.read_state_dict(str(zipped))


def test_reader_rebuilds_strided_views(tmp_path, monkeypatch):
    """A legacy file written the way torch writes one (stand-in torch modules), holding a
    transposed view into a shared storage, reads back exactly."""
    torch, utils = types.ModuleType("torch"), types.ModuleType("torch._utils")

    class FloatStorage:
        pass

    def _rebuild_tensor_v2(*args):
        raise AssertionError("never called while pickling")

    FloatStorage.__module__, _rebuild_tensor_v2.__module__ = "torch", "torch._utils"
    FloatStorage.__qualname__, _rebuild_tensor_v2.__qualname__ = "FloatStorage", "_rebuild_tensor_v2"
    torch.FloatStorage, utils._rebuild_tensor_v2 = FloatStorage, _rebuild_tensor_v2
    monkeypatch.setitem(sys.modules, "torch", torch)
    monkeypatch.setitem(sys.modules, "torch._utils", utils)
    storage = FloatStorage()

    class View:
        def __reduce__(self):
            return (_rebuild_tensor_v2, (storage, 1, (2, 2), (1, 2), False, collections.OrderedDict()))

    class Pickler(pickle.Pickler):
        def persistent_id(self, obj):
            return ("storage", FloatStorage, "k0", "cpu", 6, None) if obj is storage else None

    data = np.arange(6, dtype=np.float32)
    buf = io.BytesIO()
    for obj in (torch_weights.LEGACY_MAGIC, torch_weights.LEGACY_PROTOCOL, {"little_endian": True}):
        pickle.dump(obj, buf, protocol=2)
    Pickler(buf, protocol=2).dump(collections.OrderedDict(t=View()))
    pickle.dump(["k0"], buf, protocol=2)
    buf.write(struct.pack("<q", 6) + data.tobytes())
    path = tmp_path / "view.pth"
    path.write_bytes(buf.getvalue())
    got = torch_weights.read_state_dict(str(path))["t"]
    np.testing.assert_array_equal(got, [[1, 3], [2, 4]])


def test_feature_cache_from_another_network_is_refused(tmp_path, params):
    path = str(tmp_path / "cache.npz")
    collect.save_dataset(path, {"features": np.zeros((1, 4), np.float32)}, {"network": "resnet18", "weights": "abc"})
    with pytest.raises(UserError, match="another network"):
        collect.load_dataset(path, params)
    same_net_other_pooling = {"network": efficientnet.fingerprint("lite0", "mean"), "weights": efficientnet.weights_digest(params)}
    collect.save_dataset(path, {"features": np.zeros((1, 4), np.float32)}, same_net_other_pooling)
    assert collect.load_dataset(path, params, "mean")[1]["network"].endswith("pool-mean")
    with pytest.raises(UserError, match="another network"):
        collect.load_dataset(path, params, "halves")
    with pytest.raises(UserError, match="not found"):
        collect.load_dataset(str(tmp_path / "missing.npz"), params)
    # a config with cache_features reads a layout4 cache as its `layout` features (128 x 128: 5632 of 7168)
    feats = np.arange(2 * 7168, dtype=np.float32).reshape(2, 7168)
    cache4 = {"network": efficientnet.fingerprint("lite0", "layout4"), "weights": efficientnet.weights_digest(params)}
    collect.save_dataset(str(tmp_path / "dataset.npz"), {"features": feats}, cache4)
    cfg = {"features": "layout", "cache_features": "layout4", "camera": {"width": 128, "height": 128}}
    arrays, meta = experiment.base_dataset(cfg, str(tmp_path), params)
    np.testing.assert_array_equal(arrays["features"], feats[:, :5632])
    assert meta["network"] == efficientnet.fingerprint("lite0", "layout")
    with pytest.raises(UserError, match="another network"):
        experiment.base_dataset({k: v for k, v in cfg.items() if k != "cache_features"}, str(tmp_path), params)


def test_cli_reports_bad_input_in_one_line(tmp_path, capsys):
    from rsmp_jax.cli import main

    assert main(["nav", "run", "--work", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "heads.npz: trained heads not found" in err[0]
    assert main(["nav", "collect", "--weights", str(tmp_path / "none.pth"), "--work", str(tmp_path)]) == 2
    assert "weights file not found" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (tmp_path / "dataset.npz").exists()


def test_features_do_not_depend_on_the_batch_they_are_computed_in(params):
    """The closed loop featurises at two batch sizes (closed_loop.image_perception); a view's
    features must be the same in either (padding and batching change nothing)."""
    imgs = np.random.default_rng(0).integers(0, 256, (5, 64, 64, 3), dtype=np.uint8)
    one = collect.extract_features(params, lambda batch: batch, imgs, 1, "layout")
    four = collect.extract_features(params, lambda batch: batch, imgs, 4, "layout")
    assert one.shape == four.shape and np.allclose(one, four, rtol=1e-4, atol=1e-4), np.abs(one - four).max()
