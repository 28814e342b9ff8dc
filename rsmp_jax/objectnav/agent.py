"""One object-goal episode in closed loop: camera -> accumulated map -> (prediction) -> goal -> plan -> action.

`run_episode(scene, episode, row, settings, rules, map_config, camera)` -> a record (plain data):
every step the camera (rsmp_jax.sim.render, depth + semantics, the true pose) feeds the accumulator
(rsmp_jax.mapping.accumulator on the canvas of rsmp_jax.objectnav.canvas); a model row runs its
predictor on the egocentric map every `predict_every` steps and pastes the prediction into the canvas;
the row's belief (BELIEFS, by the row's kind) gives the goal (rsmp_jax.objectnav.goals); Dijkstra from
the agent over the free cells (rsmp_jax.objectnav.geodesic) gives the path, and the agent turns towards
the path's point `lookahead_m` along it (`lookahead`, `steer`: when another heading it can turn
to points nearer to it) or moves forward. A forward move that would leave the navigable cells of the scene (a bump) goes
up to the contact and slides the rest along the wall (`move`, Habitat's sliding); the first blocked
position ahead (or the next cell, when that is the agent's own) is then marked as an obstacle, and
from the position it started at the agent does not try that heading again (it turns to the next best
one; once every heading there is refused they are tried again: `refused_at`). Where no goal can be
reached through the inflated obstacles (the agent boxed in beside a wall), the plan is made again
without inflation, and then without the bump marks (a slide can take the agent past them into a
passage they close). A predicted goal followed `give_up_after` decisions without getting nearer is
dropped (`stalled`). The episode ends at "stop" or after rules["max_steps"]
actions. First `look_around` left turns (a look around the start, counted as actions).

Row (plain data + functions): kind "partial" (no prediction: frontier exploration on the accumulated
map), "model" (predict: ego (H, W, C) -> (mean, std) probabilities, rsmp_jax.objectnav.predictors;
the score of a cell is mean + uncertainty_weight * std of the target) or "oracle" (the true map of
the house, everything observed). Record: id, row, target, success, spl, steps, path_m, shortest_m,
final_m (metres to the target at the end), stopped, bumps, goal kinds counted, poses (T, 3) world,
seconds spent in render / accumulate / predict / plan.
"""

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from rsmp_jax.classes import FREE_SPACE, ID, NUM_CLASSES
from rsmp_jax.errors import UserError
from rsmp_jax.frames import camera_to_body
from rsmp_jax.objectnav import canvas
from rsmp_jax.objectnav.episodes import scene_cell, target_distance
from rsmp_jax.objectnav.geodesic import distance_field, path_from
from rsmp_jax.objectnav.goals import Goal, choose_goal, free_space
from rsmp_jax.objectnav.metrics import spl
from rsmp_jax.sim.agent import navigable
from rsmp_jax.sim.render import render

PHASES = ("render", "accumulate", "predict", "plan")


@dataclass(frozen=True)
class Row:
    name: str
    kind: str                      # "partial", "model" or "oracle"
    predict: Callable = None       # model rows: ego (H, W, C) -> (mean, std) probabilities
    uncertainty_weight: float = 0.0


def free_along(nav: np.ndarray, res: float, xy, yaw: float, length: float) -> tuple:
    """A straight move of `length` metres from xy along yaw, sampled every half scene cell up to its end ->
    (metres travelled before the first sample off the navigable cells, metres of that sample or None)."""
    count = max(1, int(np.ceil(length / (0.5 * res) - 1e-9)))
    s = np.arange(1, count + 1) * (length / count)
    r = np.floor((xy[1] + s * np.sin(yaw)) / res).astype(int)
    c = np.floor((xy[0] + s * np.cos(yaw)) / res).astype(int)
    ok = (r >= 0) & (r < nav.shape[0]) & (c >= 0) & (c < nav.shape[1])
    ok[ok] = nav[r[ok], c[ok]]
    if ok.all():
        return length, None
    first = int(np.argmin(ok))
    return (float(s[first - 1]) if first else 0.0), float(s[first])


def move(nav, res, pose, action: str, rules: dict) -> tuple:
    """-> (new pose, None or the metres ahead where a forward move met the edge of the navigable cells).
    A blocked forward move goes straight up to the contact, then slides what is left of it along the
    x or the y axis, whichever goes farther (Habitat's sliding along its navmesh, on the grid; scene
    walls are axis-aligned); it stops at the contact when neither slides."""
    x, y, yaw = pose
    if action == "forward":
        free, blocked = free_along(nav, res, pose[:2], yaw, rules["forward_m"])
        contact = np.array([x + free * math.cos(yaw), y + free * math.sin(yaw)])
        if blocked is not None:
            left, best = rules["forward_m"] - free, contact
            for axis, part in ((0.0, math.cos(yaw)), (math.pi / 2, math.sin(yaw))):
                if abs(part) * left > 1e-9:
                    angle = axis if part > 0 else axis + math.pi
                    slid, _ = free_along(nav, res, contact, angle, abs(part) * left)
                    end = contact + slid * np.array([math.cos(angle), math.sin(angle)])
                    if np.hypot(*(end - contact)) > np.hypot(*(best - contact)):
                        best = end
            contact = best
        return np.array([contact[0], contact[1], yaw]), blocked
    turn = math.radians(rules["turn_deg"]) * (1 if action == "left" else -1)
    return np.array([x, y, (yaw + turn + math.pi) % (2 * math.pi) - math.pi]), None


def position_key(pose) -> tuple:
    return round(float(pose[0]), 3), round(float(pose[1]), 3)


def heading_key(yaw: float) -> int:
    return int(round(math.degrees(yaw))) % 360


def turns(rules: dict) -> range:
    """The whole turns k (heading = yaw + k * turn_deg) steering weighs, from about -180 to 180 degrees."""
    half = int(math.pi // math.radians(rules["turn_deg"]))
    return range(-half, half + 1)


def steer(pose, waypoint, rules: dict, refused=frozenset()) -> str:
    """Forward if the reachable heading (the current one plus whole turns) nearest the waypoint (x, y)
    is the current one, else a turn towards it; headings in `refused` (heading_key) are skipped."""
    bearing = math.atan2(waypoint[1] - pose[1], waypoint[0] - pose[0])
    turn = math.radians(rules["turn_deg"])
    best = None
    for k in turns(rules):
        if heading_key(pose[2] + k * turn) in refused:
            continue
        off = abs((bearing - pose[2] - k * turn + math.pi) % (2 * math.pi) - math.pi)
        if best is None or off < best[0] - 1e-9:
            best = (off, k)
    if best is None:
        return "left"
    return "forward" if best[1] == 0 else ("left" if best[1] > 0 else "right")


def refused_at(refused: dict, pose, rules: dict) -> frozenset:
    """The headings (heading_key) refused at pose's position, {position_key: set}; once every heading
    steering weighs there is refused they are all forgotten (removed from `refused`), so the agent tries
    them again on its grown map instead of turning on the spot for the rest of the episode."""
    key = position_key(pose)
    here = refused.get(key, set())
    if here >= {heading_key(pose[2] + k * math.radians(rules["turn_deg"])) for k in turns(rules)}:
        refused.pop(key, None)
        return frozenset()
    return frozenset(here)


# Beliefs: (free, target, observed, pred (S, S, 3) pasted predictions of free / target / target std, cover,
# row, oracle (free, target)) -> (free_p, target_p, observed, known, score or None)
def partial_belief(free, target, observed, pred, cover, row, oracle):
    return free, target, observed, observed, None


def model_belief(free, target, observed, pred, cover, row, oracle):
    covered = cover > 0
    free_p = np.where(observed, free, np.where(covered, pred[..., 0], free))
    target_p = np.where(observed, target, np.where(covered, pred[..., 1], target))
    score = np.where(covered & ~observed, pred[..., 1] + row.uncertainty_weight * pred[..., 2], -np.inf)
    return free_p, target_p, observed, observed | covered, score


def oracle_belief(free, target, observed, pred, cover, row, oracle):
    everything = np.ones(observed.shape, bool)
    return oracle[0], oracle[1], everything, everything, None


BELIEFS = {"partial": partial_belief, "model": model_belief, "oracle": oracle_belief}


def run_episode(scene, episode: dict, row: Row, settings: dict, rules: dict, map_config, camera) -> dict:
    if row.kind not in BELIEFS:
        raise ValueError(f"row {row.name}: unknown kind {row.kind!r} (expected one of {', '.join(BELIEFS)})")
    if not canvas.fits(scene, map_config):
        raise UserError(f"episode {episode['id']}: the house ({scene.size_m[0]:.1f} x {scene.size_m[1]:.1f} m) does not "
                        f"fit the {map_config.canvas_size}-cell canvas of {map_config.resolution} m (mapping.canvas_size)")
    seconds = dict.fromkeys(PHASES, 0.0)
    res, cell_m = scene.resolution, map_config.resolution
    nav = navigable(scene, rules["agent_radius_m"])
    target = ID[episode["target"]]
    origin = canvas.canvas_pose(scene)
    state = canvas.initial(origin, map_config, NUM_CLASSES)
    shape = map_config.canvas_shape
    pred = np.zeros(shape + (3,), np.float32)
    cover = np.zeros(shape, np.float32)
    oracle = canvas.true_map(scene, target, origin, map_config) if row.kind == "oracle" else None
    bumps, suppressed, refused, memory = np.zeros(shape, bool), np.zeros(shape, bool), {}, {}
    cam = {"intrinsics": camera.intrinsics().astype(np.float32),
           "cam_to_body": np.asarray(camera_to_body(camera.height_m, camera.pitch), np.float32)}
    pose = np.asarray(episode["start"], float)
    poses, kinds, moved_m, bumped, stopped = [pose], {}, 0.0, 0, False
    for t in range(rules["max_steps"]):
        tic = time.perf_counter()
        frame = render(scene, pose, camera, with_rgb=False)
        seconds["render"] += time.perf_counter() - tic
        tic = time.perf_counter()
        state, (ego, _) = canvas.step(state, {"depth": frame["depth"], "semantic": frame["semantic"].astype(np.int32),
                                              "pose": pose.astype(np.float32)}, cam, map_config)
        free, seen_target, observed = (np.asarray(a) for a in canvas.accumulated(state, target, map_config))
        seconds["accumulate"] += time.perf_counter() - tic
        tic = time.perf_counter()
        if row.kind == "model" and t % settings["predict_every"] == 0:
            mean, std = row.predict(ego)
            pasted = np.stack([mean[..., FREE_SPACE], mean[..., target], std[..., target]], axis=-1)
            pred, cover = (np.asarray(a) for a in canvas.paste(pred, cover, pasted, pose.astype(np.float32), origin,
                                                               map_config))
        seconds["predict"] += time.perf_counter() - tic
        tic = time.perf_counter()
        belief = BELIEFS[row.kind](free, seen_target, observed, pred, cover, row, oracle)
        action = decide(pose, t, belief, bumps, suppressed, refused_at(refused, pose, rules), memory,
                        origin, settings, rules, map_config, kinds)
        seconds["plan"] += time.perf_counter() - tic
        if action == "stop":
            stopped = True
            break
        before = pose
        pose, blocked = move(nav, res, pose, action, rules)
        moved_m += float(np.hypot(*(pose[:2] - before[:2])))
        if blocked is not None:  # the first blocked position ahead, at least one cell away, is an obstacle
            bumped += 1
            heading = np.array([math.cos(before[2]), math.sin(before[2])])
            here = canvas.to_cell(origin, before[:2], map_config)
            for ahead in (blocked, blocked + cell_m, blocked + 2 * cell_m):
                r, c = canvas.to_cell(origin, before[:2] + ahead * heading, map_config)
                if (r, c) != here and 0 <= r < shape[0] and 0 <= c < shape[1]:
                    bumps[r, c] = True
                    break
            refused.setdefault(position_key(before), set()).add(heading_key(before[2]))
        poses.append(pose)
    final_m = float(target_distance(scene, episode["target"])[scene_cell(scene, pose[:2])])
    success = bool(stopped and final_m <= rules["success_m"])
    return {"id": episode["id"], "row": row.name, "target": episode["target"], "success": success,
            "spl": spl(success, episode["shortest_m"], moved_m), "steps": len(poses) - 1 + int(stopped),
            "path_m": moved_m, "shortest_m": episode["shortest_m"], "final_m": final_m, "stopped": stopped,
            "bumps": bumped, "goals": kinds, "poses": np.round(np.array(poses), 4).tolist(),
            "seconds": {k: round(v, 4) for k, v in seconds.items()}}


def decide(pose, t, belief, bumps, suppressed, refused, memory, origin, settings, rules, map_config, kinds) -> str:
    """The next action from a row's belief; updates `suppressed` (predicted goals reached in vain, or
    followed `give_up_after` decisions without getting nearer: dropped from the next decision on),
    memory["goal"] (the goal of the last step), memory["visited"] (cells within visited_m of where the
    agent has been, explored for the frontiers) and counts goal kinds."""
    if t < settings["look_around"]:
        return "left"
    cell_m = map_config.resolution
    agent = canvas.to_cell(origin, pose[:2], map_config)
    free_p, target_p, seen, known, score = belief
    rr, cc = np.ogrid[:seen.shape[0], :seen.shape[1]]
    around = np.hypot(rr - agent[0], cc - agent[1]) * cell_m
    visited = memory.setdefault("visited", np.zeros(seen.shape, bool))
    visited |= around <= settings["visited_m"]
    if score is not None:  # a predicted goal the agent stands by without seeing the target is dropped
        suppressed |= (around <= settings["suppress_m"]) & ~seen
    relaxed = ((settings["inflate_m"], bumps), (0.0, bumps), (0.0, np.zeros_like(bumps)))
    for inflate_m, marks in relaxed:  # boxed in: plan again without the inflation, then without the bump marks
        free = free_space(free_p, seen, known, marks, agent, {**settings, "inflate_m": inflate_m}, cell_m)
        source = np.zeros_like(free)
        source[agent] = True
        reach, predecessors = distance_field(free, source, cell_m, with_predecessors=True)
        goal = choose_goal(target_p, seen, score, suppressed, free, reach, agent, settings, cell_m,
                           memory.get("goal", Goal("none")), seen | visited)
        if goal.kind != "none":
            break
    kinds[goal.kind] = kinds.get(goal.kind, 0) + 1
    memory["goal"] = goal
    if goal.kind == "predicted" and stalled(memory, goal, reach[goal.cell], settings["give_up_after"], cell_m):
        suppressed |= (np.hypot(rr - goal.aim[0], cc - goal.aim[1]) * cell_m <= settings["suppress_m"]) & ~seen
    if goal.kind == "stop":
        return "stop"
    if goal.kind == "none" or goal.cell == agent:
        return "left"
    path = np.array(path_from(predecessors, goal.cell))
    return steer(pose, lookahead(canvas.to_world(origin, path, map_config), settings["lookahead_m"]), rules, refused)


def lookahead(path, metres: float) -> np.ndarray:
    """The first point of a path (N, 2) world metres at least `metres` along it from its start (its end if
    it is shorter): measured along the path, not as the crow flies, which cuts the corners (and a
    blocked move then slides away from the path)."""
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    far = np.flatnonzero(along >= metres - 1e-9)
    return path[far[0]] if far.size else path[-1]


def stalled(memory: dict, goal, distance: float, patience: int, cell_m: float) -> bool:
    """Whether a predicted goal has had `patience` decisions in a row in which its path distance did not
    fall a canvas cell below its best; memory["progress"] = (aim, best metres, decisions since the best)."""
    aim, best, since = memory.get("progress", (None, np.inf, 0))
    if aim != goal.aim or distance <= best - cell_m:
        memory["progress"] = (goal.aim, distance, 0)
        return False
    memory["progress"] = (aim, best, since + 1)
    return since + 1 >= patience
