"""The closed-loop tasks of the paper's experiments, as `closed_loop.Task`s with seeded start jitter.

    table4_tasks(building, cfg, seeds)    the nine corridor starts of Table 4 (one per SRM pose state)
    figure10_tasks(building, cfg, seeds)  Room 1 -> 2 -> 3 -> 4 from Room 1's doorway aisle

Poses are (x, y, yaw) in the building's world frame, metres and radians; `cfg` is
experiments/nav.py get_config(name). The many-building experiment (nav/buildings.py) asks for goals
in both aisles (`aisles`) and Figure 10 tours over all rooms (`goals`).
"""

import numpy as np

from rsmp_jax.nav import building as bld
from rsmp_jax.nav import closed_loop, regions
from rsmp_jax.nav.regions import SRM_NAMES


def _jitter(cfg, rng):
    jx, jy = rng.normal(0, cfg["start_jitter"]["xy"], 2)
    return np.array([jx, jy]), rng.normal(0, np.deg2rad(cfg["start_jitter"]["yaw_deg"]))


def walkable(b: bld.Building, host: int, margin: float = 0.5) -> tuple:
    """(u0, u1): the part of corridor segment `host`'s lane (m from its start) that is its own
    semantic region, `margin` m clear of its ends (a later segment's first half-width of floor is
    its parent's: a bend's corner square, a branch's mouth)."""
    c = b.corridors[host]
    start = b.corridors[c.parent].lane.half_width if c.parent >= 0 else 0.0
    return start + margin, c.lane.length() - margin


def table4_tasks(b: bld.Building, cfg: dict, seeds: int, room: int = None, seed: int = None, aisles=("A",)) -> list:
    """The nine corridor starts of Table 4 (Table 1 states), on the target room's corridor segment
    facing along it towards the room's door (default runs.table4_room), `approach` m away (from
    the side with more room); start jitter and actuation noise from `seed` (default runs.seed, the
    test seeds: never used while developing). Repeat s of the k-th state has its goal in
    aisle aisles[(s + k) % len(aisles)] of the room (default: aisle A only)."""
    run = cfg["runs"]
    target = b.room(run["table4_room"] if room is None else room)
    seed = run["seed"] if seed is None else seed
    lane = b.corridors[target.host].lane
    d = lane.direction()
    u0, u1 = walkable(b, target.host)
    from_far = (u1 - target.door_u) >= (target.door_u - u0)
    u = min(target.door_u + run["approach"], u1) if from_far else max(target.door_u - run["approach"], u0)
    facing = -d if from_far else d
    left = np.array([-facing[1], facing[0]])
    base = np.asarray(lane.start) + u * d
    tasks = []
    for state in SRM_NAMES:
        e = {"L": run["offset"], "C": 0.0, "R": -run["offset"]}[state[1]]
        phi = {"L": np.deg2rad(run["yaw_deg"]), "C": 0.0, "R": -np.deg2rad(run["yaw_deg"])}[state[3]]
        for s in range(seeds):
            rng = np.random.default_rng([seed, s, SRM_NAMES.index(state)])
            jxy, jyaw = _jitter(cfg, rng)
            xy = base + left * e + jxy
            pose = (xy[0], xy[1], regions.wrap(np.arctan2(facing[1], facing[0]) + phi + jyaw))
            aisle = aisles[(s + SRM_NAMES.index(state)) % len(aisles)]
            goal = (target.aisle_a if aisle == "A" else target.aisle_b).name
            tasks.append(closed_loop.Task(state, tuple(map(float, pose)), (goal,), int(rng.integers(1 << 31))))
    return tasks


def figure10_tasks(b: bld.Building, cfg: dict, seeds: int, goals: tuple = None, seed: int = None, start: int = 1) -> list:
    """Room 1 -> 2 -> 3 -> 4 (or the regions `goals`, in order): start in Room `start`'s (1) aisle A,
    runs.room_start_depth m in from the door, facing out (seeds from runs.seed or `seed`)."""
    r1 = b.room(start)
    goals = tuple(b.room(k).aisle_a.name for k in (2, 3, 4)) if goals is None else tuple(goals)
    seed = cfg["runs"]["seed"] if seed is None else seed
    into = r1.aisle_a.direction()
    name = "->".join([f"R{start}"] + [g[:-1] if g.endswith("A") else g for g in goals])
    tasks = []
    for s in range(seeds):
        rng = np.random.default_rng([seed, s, 99])
        jxy, jyaw = _jitter(cfg, rng)
        xy = np.array([r1.door_x, r1.door_y]) + into * cfg["runs"]["room_start_depth"] + jxy
        pose = (xy[0], xy[1], float(regions.wrap(np.arctan2(-into[1], -into[0]) + jyaw)))
        tasks.append(closed_loop.Task(name, tuple(map(float, pose)), goals, int(rng.integers(1 << 31))))
    return tasks
