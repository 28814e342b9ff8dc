"""Map prediction frame by frame, as a robot drives: an (init, step) process over a frozen pytree state.

    stream = open_stream()                        # the shipped model; or open_stream("runs/cpu-m5-s0")
    state = stream.init(first_pose, cam_to_body)
    for frame in frames:                          # {"depth", "semantic", "intrinsics", "pose"}
        state, out = stream.step(state, frame)    # out: the accumulated and the predicted map now

A frame (one camera image, numpy or jax arrays): depth (h, w) float32 metres along the optical axis,
0 = no return; semantic (h, w) int class ids of rsmp_jax.classes; intrinsics (3, 3) pinhole K; pose
(3,) world (x, y, yaw) of the body (REP 103: x forward, z up; metres, radians). cam_to_body (4, 4)
takes optical-frame points to body-frame points (rsmp_jax.frames.camera_to_body), fixed for a stream.
The image size may not change within a stream (each new size compiles again).

`step` is one jit-compiled function of (params, model state, stream state, frame): the accumulator's
step (rsmp_jax.mapping.accumulator: project, pool, register into the canvas, Bayes, back into the
current egocentric frame), then the model on that map (eval mode). Its output, all egocentric to the
frame's pose (the body at cell (H // 2, W // 2), facing row 0, rsmp_jax.frames):
  "map"            (H, W, C) float32  accumulated class probabilities (uniform where unobserved)
  "observed"       (H, W) bool        cells observed so far
  "probabilities"  (H, W, C) float32  the model's predicted class distribution (softmax of its logits)
  "prediction"     (H, W) int32       its argmax
  "origin"         (3,) float64       world (x, y, yaw) of the map's grid corner, as rsmp_jax.data.map_mcap
                                      places it (nav_msgs/OccupancyGrid's info.origin)
The state (`StreamState`) holds the accumulator's canvas (canvas_size^2 cells centred on the first pose;
evidence is kept while it stays on the canvas) and the camera extrinsics. The canvas reaches
canvas_size * resolution / 2 - depth_max metres from the first pose (47 m with the default 1024 cells
of 0.1 m, 113 MB); `step` refuses a pose beyond that (UserError) rather than map it wrongly.
The mapping settings are those of the model's dataset protocol (its config's data root), so the maps
match what the model was trained on. Compiled once per model and mapping; 0.17 s a frame at the shipped
width (M5, width 0.25) on one core of a loaded 2-core CPU, 0.04 s for the accumulator alone
(benchmarks/bench_stream.py, experiments/results/bench/stream.md).
"""

import dataclasses
import functools
import json

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.data.map_mcap import grid_origin
from rsmp_jax.errors import UserError
from rsmp_jax.mapping import accumulator
from rsmp_jax.mapping.config import MapConfig


@functools.partial(jax.tree_util.register_dataclass, data_fields=["accumulator", "cam_to_body"], meta_fields=[])
@dataclasses.dataclass(frozen=True)
class StreamState:
    accumulator: accumulator.AccumulatorState  # canvas, seen-weights and origin (the first pose)
    cam_to_body: jnp.ndarray                   # (4, 4) optical -> body


def stream_step(apply, params, model_state, state: StreamState, frame: dict, config: MapConfig):
    """The pure step: (StreamState, frame) -> (StreamState, the output of the module docstring but "origin")."""
    camera = {"intrinsics": frame["intrinsics"], "cam_to_body": state.cam_to_body}
    acc, (probs, observed) = accumulator.step(state.accumulator, frame, camera, config)
    logits = apply(params, model_state, probs[None], train=False)[0][0]
    predicted = jax.nn.softmax(logits, axis=-1)
    return StreamState(acc, state.cam_to_body), {"map": probs, "observed": observed, "probabilities": predicted,
                                                 "prediction": predicted.argmax(-1)}


@dataclasses.dataclass(frozen=True)
class Stream:
    """A model and its mapping settings, with `init` and `step` (module docstring). Holds no map: the
    state goes in and out of `step`. `step` consumes the state it is given (its buffers are donated, so
    the canvas is updated in place); to go back to a state later, keep a copy: jax.tree.map(jnp.copy, state)."""
    config: MapConfig
    params: dict
    model_state: dict
    jitted_step: object  # stream_step compiled for this model and mapping: (params, model_state, state, frame)

    def init(self, first_pose, cam_to_body) -> StreamState:
        return StreamState(accumulator.init(np.asarray(first_pose, np.float32), self.config),
                           jnp.asarray(cam_to_body, jnp.float32))

    def step(self, state: StreamState, frame: dict):
        pose, origin = np.asarray(frame["pose"], float), np.asarray(state.accumulator.origin, float)
        reach = self.config.canvas_size * self.config.resolution / 2 - self.config.depth_max
        distance = float(np.hypot(*(pose[:2] - origin[:2])))
        if not np.isfinite(pose).all() or pose.shape != (3,) or distance > reach:
            raise UserError(f"stream: pose {pose.tolist()} lies {distance:.1f} m from the first pose "
                            f"{origin.tolist()}, beyond the canvas's reach of {reach:.1f} m (canvas_size "
                            f"{self.config.canvas_size}); start a new stream there, or open one with a larger canvas")
        frame = {"depth": jnp.asarray(frame["depth"], jnp.float32), "semantic": jnp.asarray(frame["semantic"], jnp.int32),
                 "intrinsics": jnp.asarray(frame["intrinsics"], jnp.float32), "pose": jnp.asarray(pose, jnp.float32)}
        state, out = self.jitted_step(self.params, self.model_state, state, frame)
        return state, {**out, "origin": grid_origin(pose, self.config.map_shape, self.config.resolution)}


_STEPS = {}  # (model config, mapping) -> its jitted step, so opening a stream again does not recompile


def make_stream(model, params, model_state, mapping: MapConfig) -> Stream:
    """A Stream of any model honouring rsmp_jax.models' contract (e.g. freshly initialised, for timing)."""
    key = (json.dumps(model.config, sort_keys=True), mapping)
    if key not in _STEPS:
        # the state is donated: the canvas (113 MB at 1024 cells) is updated in place, not copied every frame
        _STEPS[key] = jax.jit(functools.partial(stream_step, model.apply, config=mapping), donate_argnums=(2,))
    return Stream(mapping, params, model_state, _STEPS[key])


def open_stream(source=None, canvas_size: int = 1024) -> Stream:
    """The Stream of a run directory or a shipped-model folder (None: the shipped model), with the mapping
    settings of its dataset protocol and a canvas of canvas_size cells."""
    from rsmp_jax.data.plan import load_protocol, protocol_of_folder
    from rsmp_jax.eval.shipped import load_model

    config, model, params, model_state, _ = load_model(source)
    protocol = protocol_of_folder(config["data"]["root"])
    mapping = load_protocol(protocol)["mapping"] if protocol else {}
    mapping = MapConfig(**{**mapping, "canvas_size": canvas_size,
                           "max_canvas_size": max(canvas_size, mapping.get("max_canvas_size", 1024))})
    if list(mapping.map_shape) != list(config["data"]["map_shape"][:2]):
        raise UserError(f"{source or 'shipped model'}: maps of {mapping.map_shape} cells from its protocol "
                        f"{protocol}, but the model expects {config['data']['map_shape'][:2]}")
    return make_stream(model, params, model_state, mapping)
