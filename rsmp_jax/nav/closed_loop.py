"""Closed-loop navigation runs: render -> frozen features -> three heads -> decision -> robot.

Episodes run in lock step so every step renders and featurises all live episodes in batches of
cfg["batch"] (padded, so one shape compiles, the same as the collection's). Per episode and step:
camera image at the true pose -> PRM / 3RM / SRM probabilities -> controller.step (which never
sees the pose) -> noisy robot.step. An episode is a start pose and a sequence of goal regions
(Table 4: one goal; Figure 10: R2A, R3A, R4A); after reaching a goal the next task begins by
turning round, then localising again with the PRM (control setting `relocalise`) or starting from
the goal just reached. A goal counts as reached when the controller says "done" and the robot truly
stands in the goal region; an episode succeeds when all its goals are reached within
`max_steps` steps each.

    perceive = image_perception(env["render"], models, cfg)   # or oracle_perception(building)
    results = run(tasks, env, perceive, names, cfg)            # one result dict per task

`env`: {"building", "world", "render", optionally "graph": the topology the planner uses
(topology.load_topology of a user's file; default: built from the building)}; `models`: {"features": efficientnet params, "heads":
{"prm", "rrm", "srm"} head params}; `names`: the heads' class names. A perception maps poses
(n, 3) to {"prm", "rrm", "srm"} (n, C) probabilities: `image_perception` renders the camera at
those poses and runs the network (it never passes the pose on), `oracle_perception` returns the
one-hot ground truth, an upper bound that separates perception errors from control errors.
"""

import heapq
from dataclasses import dataclass

import jax
import numpy as np
from tqdm import tqdm

from rsmp_jax.errors import UserError
from rsmp_jax.nav import controller, heads, robot
from rsmp_jax.nav.collect import extract_features
from rsmp_jax.nav.regions import prm_names, semantic_region
from rsmp_jax.nav.topology import build_graph, make_plan, rrm_class_names


@dataclass(frozen=True)
class Task:
    name: str
    start: tuple          # (x, y, yaw) world pose
    goals: tuple          # semantic region names, visited in order
    seed: int             # noise seed (actuation noise; start jitter is already in `start`)


def _predict(head_params, feats, relu_logits):
    return {k: heads.predict(p, feats, relu_logits) for k, p in head_params.items()}


_predict_jit = jax.jit(_predict, static_argnames="relu_logits")


def geodesic(world: robot.World, a, b) -> float:
    """Shortest collision-free path length (m) from a to b on the clearance grid (8-connected
    Dijkstra over cells where the robot's disc fits); inf when unreachable."""
    res = world.resolution
    free = world.clearance >= world.radius
    start = (int(a[1] / res), int(a[0] / res))
    goal = (int(b[1] / res), int(b[0] / res))
    dist = {start: 0.0}
    heap = [(0.0, start)]
    steps = [(dr, dc, np.hypot(dr, dc) * res) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
    h, w = free.shape
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return d
        if d > dist.get((r, c), np.inf):
            continue
        for dr, dc, cost in steps:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and free[rr, cc] and d + cost < dist.get((rr, cc), np.inf):
                dist[(rr, cc)] = d + cost
                heapq.heappush(heap, (d + cost, (rr, cc)))
    return float("inf")


def image_perception(render, models: dict, cfg: dict):
    """poses -> camera images -> frozen features -> the three heads' probabilities. Batches of
    cfg["batch"], or of a quarter of it when at most that many episodes are live (the long tail of
    multi-goal runs: two compiled shapes instead of padding one or two views to a full batch)."""
    small = max(1, cfg["batch"] // 4)

    def perceive(poses):
        batch = small if len(poses) <= small else cfg["batch"]
        feats = extract_features(models["features"], render, poses, batch, cfg["pooling"])
        return {k: np.asarray(v) for k, v in _predict_jit(models["heads"], feats, cfg["relu_logits"]).items()}
    return perceive


def oracle_perception(b):
    """poses -> one-hot ground-truth labels (regions.py); undefined SRM states read as PCOC."""
    from rsmp_jax.nav import regions

    n_prm, n_rrm = len(regions.prm_names(b)), len(regions.rrm_names(b))

    def perceive(poses):
        prm = np.maximum(regions.semantic_region(b, poses[:, :2]), 0)
        rrm = regions.rotation_region(b, poses)
        srm = np.array([regions.pose_state(b, p) for p in poses])
        srm = np.where(srm < 0, regions.SRM_NAMES.index("PCOC"), srm)
        return {"prm": np.eye(n_prm)[prm], "rrm": np.eye(n_rrm)[rrm], "srm": np.eye(len(regions.SRM_NAMES))[srm]}
    return perceive


def run(tasks, env: dict, perceive, names: dict, cfg: dict, desc: str = None) -> list:
    """Run every task in closed loop; returns one result dict per task."""
    b, world = env["building"], env["world"]
    region_names = prm_names(b)
    ctrl_cfg = dict(cfg["control"], dt=cfg["robot"]["dt"])
    graph = env.get("graph") or build_graph(b)
    if tuple(graph.nodes) != tuple(names["prm"]) or rrm_class_names(graph) != tuple(names["rrm"]):
        raise UserError(f"topology: regions {list(graph.nodes)} / rotation regions {list(rrm_class_names(graph))} are not "
                        f"the heads' classes {names['prm']} / {names['rrm']}")
    plan_fn = lambda start, goal: make_plan(graph, start, goal)
    n = len(tasks)
    rngs = [np.random.default_rng(t.seed) for t in tasks]
    robots = [robot.init(t.start) for t in tasks]
    ctrls = [controller.init(t.goals[0]) for t in tasks]
    goal_idx = [0] * n
    steps_on_goal = [0] * n
    reached = [[] for _ in range(n)]
    stops = [[] for _ in range(n)]
    traj = [[np.array(t.start)] for t in tasks]
    finished = [False] * n
    bumped = [False] * n  # the bumper: each episode's last move was blocked
    max_steps = cfg["max_steps"]
    total = 0
    bar = tqdm(total=n, desc=desc, disable=desc is None, unit="episode")
    while not all(finished):
        live = [i for i in range(n) if not finished[i]]
        probs = perceive(np.stack([robots[i].pose for i in live]))
        for j, i in enumerate(live):
            p = {k: v[j] for k, v in probs.items()}
            ctrls[i], command = controller.step(ctrls[i], p, names, plan_fn, ctrl_cfg, steps_on_goal[i], bumped[i])
            before = robots[i].collisions
            robots[i] = robot.step(world, robots[i], command, rngs[i], cfg["robot"])
            bumped[i] = robots[i].collisions > before
            traj[i].append(robots[i].pose.copy())
            steps_on_goal[i] += 1
            total += 1
            if ctrls[i].mode == "done" or steps_on_goal[i] >= max_steps:
                k = int(semantic_region(b, robots[i].pose[:2]))
                here = region_names[k] if k >= 0 else "outside"
                ok = ctrls[i].mode == "done" and here == tasks[i].goals[goal_idx[i]]
                reached[i].append({"goal": tasks[i].goals[goal_idx[i]], "reached": ok, "stopped_in": here,
                                   "steps": steps_on_goal[i], "events": list(ctrls[i].events)})
                stops[i].append(robots[i].pose.copy())
                goal_idx[i] += 1
                if not ok or goal_idx[i] >= len(tasks[i].goals):
                    finished[i] = True
                    bar.update(1)
                else:
                    known = "" if cfg["control"]["relocalise"] else tasks[i].goals[goal_idx[i] - 1]
                    ctrls[i] = controller.init(tasks[i].goals[goal_idx[i]], turn_first=np.pi, start=known)
                    steps_on_goal[i] = 0
    bar.close()
    out = []
    for i, t in enumerate(tasks):
        success = all(r["reached"] for r in reached[i]) and len(reached[i]) == len(t.goals)
        points = [np.array(t.start)] + stops[i]
        shortest = sum(geodesic(world, points[k][:2], points[k + 1][:2]) for k in range(len(points) - 1)) if success else float("nan")
        out.append({"task": t.name, "seed": t.seed, "goals": list(t.goals), "success": bool(success),
                    "legs": reached[i], "path_length": robots[i].path_length, "shortest": shortest,
                    "collisions": robots[i].collisions, "steps": len(traj[i]) - 1,
                    "trajectory": np.stack(traj[i])})
    return out
