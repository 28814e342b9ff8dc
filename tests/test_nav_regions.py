"""Region labels, topology and planner, Table 2 control and a short closed loop (rsmp_jax/nav)."""

from pathlib import Path

import numpy as np
import pytest

from rsmp_jax.configs import load_attribute, load_config
from rsmp_jax.errors import UserError
from rsmp_jax.nav import building as bld
from rsmp_jax.nav import closed_loop, collect, controller, regions, robot, topology
from rsmp_jax.nav.regions import SRM_NAMES, prm_names, rrm_names


NAV_CONFIGS = Path(__file__).resolve().parents[1] / "experiments" / "nav.py"
CFG = load_config(f"{NAV_CONFIGS}:smoke")
B = bld.make_building(CFG["building"])
GRID = bld.rasterise(B)
WORLD = robot.make_world(GRID, CFG["robot"]["radius"])
YC = B.corridor.start[1]


def test_class_counts_follow_eqs_1_6_7_8():
    assert len(prm_names(B)) == 9                      # Eq. 1: 4 rooms x 2 aisles + 1 corridor
    assert len(rrm_names(B)) == 21                     # Eqs. 6-8: 4 x (3 n_T + 2 n_L = 2) + 3 x 4 + 1
    assert len(SRM_NAMES) == 9 and SRM_NAMES[0] == "PLOR" and SRM_NAMES[4] == "PCOC"  # Table 2 order


def test_semantic_regions_of_hand_made_points():
    r1, r2 = B.room(1), B.room(2)
    pts = {"C": (5.0, YC), "R1A": (r1.door_x, r1.interior[3] - 1.0), "R1B": (r1.aisle_b.end[0] - 0.3, r1.aisle_b.end[1]),
           "R2A": (r2.door_x, r2.door_y), "R2B": (r2.aisle_b.end[0], r2.aisle_b.end[1])}
    got = regions.semantic_region(B, np.array(list(pts.values())))
    assert [prm_names(B)[k] for k in got] == list(pts)
    assert regions.semantic_region(B, np.array([0.05, 0.05])) == -1  # outside the building


def test_rotation_regions_of_hand_made_poses():
    r1, r2 = B.room(1), B.room(2)
    name = lambda pose: rrm_names(B)[regions.rotation_region(B, np.array(pose))]
    assert name((r1.door_x - 0.2, YC + 0.1, 0.1)) == "RR11"           # corridor, travelling +x at room 1's door
    assert name((r1.door_x + 0.2, YC, np.pi - 0.1)) == "RR12"         # travelling -x
    assert name((r1.door_x, YC - 0.2, np.pi / 2)) == "RR13"           # leaving room 1 (south), facing north
    assert name((r2.door_x, YC + 0.2, -np.pi / 2)) == "RR23"          # leaving room 2 (north), facing south
    assert name((r1.door_x - 0.2, YC, np.pi / 2 + 1.0)) == "none"     # right place, wrong heading
    assert name((r1.door_x - 1.0, YC, 0.0)) == "none"                 # too early
    corner = r1.aisle_a.end
    assert name((corner[0], corner[1] + 0.2, -np.pi / 2)) == "L11"    # end of aisle A, facing the far wall
    assert name((corner[0] + 0.2, corner[1], np.pi)) == "L12"         # aisle B, facing back to the corner


def test_pose_states_of_table_1():
    state = lambda pose: SRM_NAMES[regions.pose_state(B, np.array(pose))]
    assert state((5.0, YC, 0.0)) == "PCOC"
    assert state((5.0, YC + 0.5, 0.0)) == "PLOC"                    # travelling +x, north is the left
    assert state((5.0, YC + 0.5, np.pi)) == "PROC"                  # travelling -x, north is the right
    assert state((5.0, YC - 0.5, -0.3)) == "PROR"                   # right of centre, turned right
    assert state((5.0, YC, 0.3)) == "PCOL"
    r2 = B.room(2)
    assert state((r2.door_x + 0.2, r2.door_y, np.pi / 2 + 0.3)) == "PROL"  # doorway, entering northwards
    assert regions.pose_state(B, np.array([3.5, YC, np.pi / 2])) == -1  # across the corridor, no door near: no lane state
    # beside Room 2's door axis after an early or late turn (off aisle A's strip): its side of the axis
    assert state((r2.door_x - 0.8, YC + 0.3, np.pi / 2)) == "PLOC"         # facing north, west of the axis: left
    assert state((r2.door_x + 0.7, YC - 0.2, np.pi / 2 - 0.3)) == "PROR"
    assert state((r2.door_x - 0.8, YC + 0.3, -np.pi / 2)) == "PROC"        # walking out of Room 2, west of the axis
    assert regions.pose_state(B, np.array([r2.door_x - 1.3, YC, np.pi / 2])) == -1  # beyond the corridor's half width


def test_planner_on_the_paper_graph():
    g = topology.build_graph(B)
    assert len(g.edges) == 20 and set(g.nodes) == set(prm_names(B))
    assert topology.fewest_regions_path(g, "R1A", "R2A") == ("R1A", "C", "R2A")
    assert topology.fewest_regions_path(g, "R3B", "R1B") == ("R3B", "R3A", "C", "R1A", "R1B")
    plan = topology.make_plan(g, "R1A", "R2A")  # Figure 10's first task: exit left, enter right
    assert plan.legs[0].expect == {"RR13": +1} and plan.legs[1].expect == {"RR22": -1} and plan.legs[2].expect == {}
    plan = topology.make_plan(g, "C", "R2A")    # from the corridor the direction is unknown: both entrances
    assert plan.legs[0].expect == {"RR21": +1, "RR22": -1}
    with pytest.raises(UserError, match="unknown region 'R9A'"):
        topology.make_plan(g, "C", "R9A")


def test_topology_file_gives_the_same_plans_and_refuses_bad_values(tmp_path):
    g = topology.build_graph(B)
    path = tmp_path / "building.json"
    path.write_text(topology.topology_json(topology.building_spec(B)))
    h = topology.load_topology(str(path))
    assert h.nodes == g.nodes and h.edges == g.edges and topology.rrm_class_names(h) == rrm_names(B)
    # the one-corridor form of the file ("corridor", doors without "corridor") reads the same
    spec = topology.building_spec(B)
    old = dict({k: v for k, v in spec.items() if k != "corridors"}, corridor="C",
               doors=[{k: v for k, v in d.items() if k != "corridor"} for d in spec["doors"]])
    assert topology.graph_from_spec(old) == h
    for start in ("C",) + g.nodes[:-1]:
        for goal in g.nodes[:-1]:
            if goal != start:
                assert topology.make_plan(h, start, goal) == topology.make_plan(g, start, goal), (start, goal)
    # a hand-written two-room building: doors left and right, one corner
    spec = {"corridor": "hall", "regions": ["lab", "lab_back", "office", "hall"],
            "doors": [{"room": "office", "along_m": 2.0, "side": "left"}, {"room": "lab", "along_m": 9.0, "side": "right"}],
            "corners": [{"from": "lab", "to": "lab_back", "turn": "left"}]}
    plan = topology.make_plan(topology.graph_from_spec(spec), "office", "lab_back")
    # out of the office (door on the left = north) facing south, towards larger along_m: turn left;
    # enter the lab (door on the right) travelling towards larger along_m: turn right
    assert plan.regions == ("office", "hall", "lab", "lab_back")
    assert [leg.expect for leg in plan.legs] == [{"RR13": 1}, {"RR21": -1}, {"L11": 1}, {}]
    for bad, match in ((dict(spec, doors=[{"room": "office", "along_m": 2.0, "side": "up"}]), "doors\\[0\\].side 'up'"),
                       (dict(spec, regions=["lab", "office"]), "corridors \\['hall'\\] must be regions"),
                       (dict(spec, doors=[{"room": "hall", "along_m": 2.0, "side": "left"}]), "other than its corridor"),
                       (dict(spec, corners=[{"from": "lab", "to": "attic", "turn": "left"}]), "'attic'")):
        with pytest.raises(UserError, match=match):
            topology.graph_from_spec(bad)
    bad_file = tmp_path / "bad.json"
    bad_file.write_text("{")
    with pytest.raises(UserError, match="bad.json: not a readable topology"):
        topology.load_topology(str(bad_file))


@pytest.mark.parametrize("state", SRM_NAMES)
def test_each_table_2_strategy_moves_the_robot_the_right_way(state):
    """From a pose in `state`, the strategy's command reduces |offset| and/or |heading error|."""
    cfg = dict(CFG["control"], dt=CFG["robot"]["dt"])
    e0 = {"L": 0.5, "C": 0.0, "R": -0.5}[state[1]]
    phi0 = {"L": 0.3, "C": 0.0, "R": -0.3}[state[3]]
    start = np.array([5.0, YC + e0, phi0])
    assert SRM_NAMES[regions.pose_state(B, start)] == state
    s = robot.init(start)
    quiet = dict(CFG["robot"], noise_scale=0.0, noise_yaw=0.0)
    for _ in range(3):
        s = robot.step(WORLD, s, controller.strategy(state, cfg), np.random.default_rng(0), quiet)
    e1, phi1 = regions.lane_frame(B.corridor, s.pose, reverse=False)
    assert s.pose[0] > start[0]                                   # always some progress along the corridor
    assert (abs(e1) < abs(e0)) == (e0 != 0) and (abs(phi1) < abs(phi0)) == (phi0 != 0)
    if e0 == 0:
        assert abs(e1) < 0.05
    if phi0 == 0:
        assert abs(phi1) < 1e-9


def test_look_around_localises_on_the_sum_over_one_full_turn():
    """With `look_around` the robot turns once round in place (the commands' yaw sums to 2 pi) and
    takes the region with the largest summed PRM probability; standing still, the first frames'
    majority names another region when the PRM is wrong looking one way."""
    names = {"prm": ["A", "B", "C"], "rrm": ["none"], "srm": list(SRM_NAMES)}
    cfg = dict(CFG["control"], dt=CFG["robot"]["dt"], localise=3)
    plan_fn = lambda start, goal: topology.Plan((start,), ())

    def localise(look):
        state, yaw, frames = controller.init("C"), 0.0, 0
        while state.mode == "localise":
            facing_b = abs(np.angle(np.exp(1j * yaw))) < 0.5           # wrong (B, confidently) facing its start way
            prm = np.array([0.0, 0.9, 0.1]) if facing_b else np.array([0.6, 0.0, 0.4])
            probs = {"prm": prm, "rrm": np.ones(1), "srm": np.eye(9)[SRM_NAMES.index("PCOC")]}
            state, command = controller.step(state, probs, names, plan_fn, dict(cfg, look_around=look))
            assert command[0] == command[1] == 0.0
            yaw += command[2] * cfg["dt"]
            frames += 1
        return state.plan.regions[0], yaw, frames

    assert localise(False) == ("B", 0.0, 3)
    start, yaw, frames = localise(True)
    assert start == "A" and yaw == pytest.approx(2 * np.pi) and frames == int(np.ceil(2 * np.pi / (cfg["turn_rate"] * cfg["dt"]))) + 1


def test_a_turn_starts_on_confirm_frames_of_an_expected_rotation_region():
    """The 3RM detection (controller.rotation_seen): its top class, or with rrm_expected the most
    probable expected region, at least rrm_min_prob; `confirm` such frames in a row start the turn."""
    names = {"prm": ["C", "R1A"], "rrm": ["RR11", "RR12", "RR21", "none"], "srm": list(SRM_NAMES)}
    expect = {"RR11": 1, "RR12": -1}
    cfg = dict(CFG["control"], dt=CFG["robot"]["dt"], rrm_min_prob=0.3, rrm_expected=False, confirm=2)
    split = np.array([0.32, 0.0, 0.36, 0.32])      # an unexpected region on top, an expected one >= 0.3
    assert controller.rotation_seen(split, names["rrm"], expect, cfg) == "RR21"
    assert controller.rotation_seen(split, names["rrm"], expect, dict(cfg, rrm_expected=True)) == "RR11"
    weak = np.array([0.25, 0.1, 0.35, 0.3])
    assert controller.rotation_seen(weak, names["rrm"], expect, dict(cfg, rrm_expected=True)) == "none"
    assert controller.rotation_seen(np.array([0.0, 0.29, 0.0, 0.71]), names["rrm"], expect, cfg) == "none"
    plan = topology.Plan(("C", "R1A"), (topology.Leg("C", expect), topology.Leg("R1A", {})))

    def frames_to_turn(sequence, **over):
        state = controller.ControllerState("R1A", plan=plan, mode="follow")
        for t, p in enumerate(sequence):
            probs = {"prm": np.array([1.0, 0.0]), "rrm": np.asarray(p), "srm": np.eye(9)[SRM_NAMES.index("PCOC")]}
            state, _ = controller.step(state, probs, names, None, dict(cfg, **over), t)
            if state.mode == "turn":
                return t + 1, state.turn_left
        return None

    door = [0.0, 0.45, 0.2, 0.35]                                                 # RR12 on top, below 0.5
    assert frames_to_turn([door, door]) == (2, -np.pi / 2)                       # RR12: turn right
    assert frames_to_turn([door, [0, 0, 0, 1.0], door]) is None                   # not two in a row
    assert frames_to_turn([door, [0, 0, 0, 1.0], door], confirm=1) == (1, -np.pi / 2)
    assert frames_to_turn([door, door], rrm_min_prob=0.5) is None
    assert frames_to_turn([split, split]) is None and frames_to_turn([split, split], rrm_expected=True) == (2, np.pi / 2)
    # rrm_window: the expected region's probability summed over the leg's last W frames / W
    none = [0, 0, 0, 1.0]
    window = dict(confirm=1, rrm_expected=True, rrm_window=3, rrm_min_prob=0.28)
    assert frames_to_turn([door, none, none, none], confirm=1) == (1, -np.pi / 2)   # one frame suffices without
    assert frames_to_turn([door, none, none, none], **window) is None              # a single spike: 0.15 at most
    assert frames_to_turn([door, none, door, none], **window) == (3, -np.pi / 2)    # flicker: (0.45 + 0 + 0.45) / 3
    assert frames_to_turn([none, door, none, none, door, none], **window) is None  # 0.45 a frame, 3 frames apart


def test_a_blocked_turn_is_backed_off_undone_and_the_leg_walked_on_before_looking_again():
    """bump_retry: bump_retry blocked steps on a leg that began with a turn -> back off along the
    leg's own moves (blocked ones without their translation), turn back, the leg before again,
    retry_walk steps on Table 2 alone (a door seen then is ignored), then look again."""
    names = {"prm": ["C", "R1A"], "rrm": ["RR12", "none"], "srm": list(SRM_NAMES)}
    plan = topology.Plan(("C", "R1A"), (topology.Leg("C", {"RR12": 1}), topology.Leg("R1A", {})))
    cfg = dict(CFG["control"], dt=CFG["robot"]["dt"], confirm=1, rrm_min_prob=0.5, bump_retry=3, retry_walk=2)
    door, none = np.array([0.9, 0.1]), np.array([0.0, 1.0])
    turn = int(np.ceil(np.pi / 2 / (cfg["turn_rate"] * cfg["dt"])))          # steps of a 90 degree turn

    def drive(frames, **over):
        state, log = controller.ControllerState("R1A", plan=plan, mode="follow"), []
        for t, (rrm, srm, bumped) in enumerate(frames):
            probs = {"prm": np.array([1.0, 0.0]), "rrm": rrm, "srm": np.eye(9)[SRM_NAMES.index(srm)]}
            state, command = controller.step(state, probs, names, None, dict(cfg, **over), t, bumped)
            log.append((state.mode, state.leg, command))
        return state, log

    # the door; the turn; 2 free moves (the first correcting: PLOR turns and strafes), 3 blocked ones (each bump is
    # read on the next frame); then the door only
    frames = ([(door, "PCOC", False)] + [(none, "PCOC", False)] * turn + [(none, "PLOR", False)] + [(none, "PCOC", False)] * 2
              + [(none, "PCOC", True)] * 2 + [(door, "PCOC", True)] + [(door, "PCOC", False)] * (6 + turn + 3))
    state, log = drive(frames)
    modes = [m for m, _, _ in log]
    assert modes[0] == "turn" and log[turn][:2] == ("follow", 1)                 # the door: turn left, leg 1
    k = turn + 6                                                                 # the third bump read
    assert modes[k] == "back" and modes[k + 6] == "turn" and log[k + 6][1] == 0  # 5 moves replayed, then back to leg 0
    moved = [c for _, _, c in log[turn + 1:turn + 3]]                            # the two free moves
    replay = [c for _, _, c in log[k + 1:k + 6]]
    assert np.allclose(replay[:3], 0) and np.allclose(replay[3:], [-moved[1], -moved[0]]) and moved[0][2] != 0
    assert sum(c[2] for _, _, c in log[k + 6:k + 7 + turn]) * cfg["dt"] == pytest.approx(-np.pi / 2)  # turned back
    after = k + 7 + turn
    assert modes[after - 1:after + 3] == ["follow", "follow", "follow", "turn"]  # two blind steps, then the door again
    assert [e for _, e in state.events][1] == "blocked 3 steps: back off, turn back, walk 2 steps, look again"
    off, log_off = drive(frames, bump_retry=0)
    assert set(m for m, _, _ in log_off[turn:]) == {"follow"} and off.leg == 1


def test_robot_is_blocked_by_walls_and_counts_the_collision():
    s = robot.init((5.0, YC + 0.7, np.pi / 2))  # 0.3 m from the north wall, facing it
    quiet = dict(CFG["robot"], noise_scale=0.0, noise_yaw=0.0)
    for _ in range(5):
        s = robot.step(WORLD, s, np.array([0.5, 0.0, 0.0]), np.random.default_rng(0), quiet)
    assert s.collisions >= 3 and s.pose[1] < YC + 1.0 - CFG["robot"]["radius"] + 1e-6


@pytest.mark.parametrize("look_around", [False, True])
def test_short_closed_loop_run_reaches_its_goal(look_around):
    """Corridor -> Room 2 with the ground-truth perception (the controller only ever sees the
    three label vectors) and 10% actuation noise, localising standing still or on a full turn."""
    r2 = B.room(2)
    tasks = [closed_loop.Task("near", (r2.door_x - 1.6, YC - 0.3, 0.15), ("R2A",), 3)]
    names = {"prm": list(prm_names(B)), "rrm": list(rrm_names(B)), "srm": list(SRM_NAMES)}
    env = {"building": B, "world": WORLD}
    cfg = dict(control=dict(CFG["control"], look_around=look_around), robot=CFG["robot"], max_steps=150, batch=1, relu_logits=True)
    (res,) = closed_loop.run(tasks, env, closed_loop.oracle_perception(B), names, cfg)
    assert res["success"] and res["collisions"] == 0
    assert [e for _, e in res["legs"][0]["events"]][:2] == ["start region C: plan C-R2A", "RR21: turn left"]
    assert 1.0 <= res["path_length"] / res["shortest"] < 1.6
    # a goal behind the robot is not reached: it walks away along the corridor and times out
    (bad,) = closed_loop.run([closed_loop.Task("away", (r2.door_x - 1.6, YC, np.pi), ("R2A",), 3)],
                             env, closed_loop.oracle_perception(B), names, dict(cfg, max_steps=40))
    assert not bad["success"]


def test_a_door_named_early_is_retried_after_the_bump():
    """A perception that names Room 2's door 1 m early (the 3RM's failure in experiments/results/nav/README.md, "Sixth
    run") turns the robot into the wall beside the door: without bump_retry it stays blocked, with it
    the robot backs off, walks on and turns again at the door."""
    r2 = B.room(2)
    oracle = closed_loop.oracle_perception(B)

    def early(poses):
        out = oracle(poses)
        out["rrm"] = oracle(poses + np.array([1.0, 0.0, 0.0]))["rrm"]
        return out
    names = {"prm": list(prm_names(B)), "rrm": list(rrm_names(B)), "srm": list(SRM_NAMES)}
    tasks = [closed_loop.Task("early", (r2.door_x - 2.5, YC - 0.1, 0.0), ("R2A",), s) for s in (1, 2)]
    env = {"building": B, "world": WORLD}
    runs = {n: closed_loop.run(tasks, env, early, names, dict(control=dict(CFG["control"], bump_retry=n, retry_walk=2),
                                                             robot=CFG["robot"], max_steps=300, batch=1, relu_logits=True))
            for n in (0, 5)}
    assert not any(r["success"] for r in runs[0]) and all(r["collisions"] > 200 for r in runs[0])
    assert all(r["success"] for r in runs[5]) and all(r["collisions"] < 20 for r in runs[5])
    assert all("blocked 5 steps: back off, turn back, walk 2 steps, look again" in [e for _, e in r["legs"][0]["events"]]
               for r in runs[5])


def test_collection_protocols():
    rng = np.random.default_rng(0)
    poses, protocol = collect.collect_poses(B, WORLD, CFG["collect"], CFG["jitter"], 0)
    assert set(np.unique(protocol)) == {0, 1, 2}
    labels = collect.label_poses(B, poses)
    assert (labels["prm"][protocol == 0] >= 0).all()
    rr = labels["rrm"][protocol == 1]
    assert len(np.unique(rr)) >= 15  # most recognition regions sampled, plus none
    srm = collect.srm_poses(B, 4.0, 1, regions.Tolerances(), CFG["robot"]["radius"], rng)
    states = np.array([regions.pose_state(B, p) for p in srm])
    assert (states >= 0).mean() > 0.9 and len(np.unique(states[states >= 0])) == 9
    # the paper's discrete poses (srm_grid): per station and direction the nine states in Table 2
    # order, each at fixed poses that lie in the state they are collected for, none near a bin edge
    for per_state in (1, 2):
        grid = collect.srm_poses(B, 4.0, per_state, regions.Tolerances(), CFG["robot"]["radius"], rng, grid=True)
        intended = np.tile(np.repeat(np.arange(9), per_state), len(grid) // (9 * per_state))
        got = np.array([regions.pose_state(B, p) for p in grid])
        assert (got == intended).all() and not regions.near_bin_edge(B, grid).any()
        again = collect.srm_poses(B, 4.0, per_state, regions.Tolerances(), CFG["robot"]["radius"], np.random.default_rng(5), grid=True)
        assert np.array_equal(grid, again)  # no randomness


def test_splits_are_spatially_disjoint_with_a_gap():
    """No test (or val) image lies within 0.5 m and 15 degrees of a training image of the same head;
    PRM and SRM hold out whole 1 m blocks (stations), the 3RM blocks x 45 degree yaw sectors."""
    poses, protocol = collect.collect_poses(B, WORLD, CFG["collect"], CFG["jitter"], 0)
    arrays = dict(poses=poses, protocol=protocol, **collect.label_poses(B, poses))
    splits = collect.head_splits(arrays, CFG["split"], CFG["heads"]["protocols"])
    for head, split in splits.items():
        assert set(np.unique(split)) <= {-1, 0, 1, 2} and (split == 0).sum() > 0 and (split == 2).sum() > 0, head
        assert (split[arrays[head] < 0] == -1).all()
        assert (split[~np.isin(protocol, CFG["heads"]["protocols"][head])] == -1).all()
        train, held = poses[split == 0], poses[split >= 1]
        d = np.linalg.norm(held[:, None, :2] - train[None, :, :2], axis=-1)
        dyaw = np.abs(regions.wrap(held[:, None, 2] - train[None, :, 2]))
        assert not ((d < 0.5) & (dyaw < np.deg2rad(15.0))).any(), head
        sectors = CFG["split"]["sectors"][head]
        units = collect.split_units(poses, CFG["split"]["block"], sectors)
        for u in np.unique(units[split >= 1]):  # a held-out unit is held out whole (its used images)
            assert len(np.unique(split[(units == u) & (split >= 0)])) == 1
    block = np.floor(poses[:, :2] / CFG["split"]["block"]).astype(int)
    prm = splits["prm"]
    for cell in np.unique(block[prm == 2], axis=0):  # a PRM test block has no image in training
        assert not (prm[(block == cell).all(1)] == 0).any()
    # the near-duplicate check itself, on hand-made poses
    a = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.9, 0.0, 0.0]])
    assert collect.near_any(a, np.array([[0.3, 0.0, 0.1]]), 0.5, 15.0).tolist() == [True, False, False]


def test_mirrored_srm_views_get_the_mirrored_state_and_only_train_images_are_mirrored():
    """regions.mirror_state is the state of the pose mirrored about the lane's centre line (offset and
    heading negated), checked on random corridor poses of both directions; heads.mirror
    (experiment._fit_rows) adds the mirrors of the rows it is given and of no others."""
    from rsmp_jax.nav import experiment

    assert [SRM_NAMES[regions.mirror_state(SRM_NAMES.index(n))] for n in ("PLOR", "PCOC", "PROC", "PCOL")] == \
        ["PROL", "PCOC", "PLOC", "PCOR"]
    assert regions.mirror_state(np.array([-1, 0, 8])).tolist() == [-1, 8, 0]
    rng = np.random.default_rng(3)
    checked = 0
    for heading in (0.0, np.pi):
        for _ in range(200):
            x, d, a = rng.uniform(1.0, 3.0), rng.uniform(-0.8, 0.8), rng.uniform(-0.6, 0.6)  # west of Room 1's door
            s, m = (regions.pose_state(B, np.array(p)) for p in ((x, YC + d, heading + a), (x, YC - d, heading - a)))
            if s >= 0 and not regions.near_bin_edge(B, np.array([[x, YC + d, heading + a]])).any():
                assert m == regions.mirror_state(s), (x, d, a, heading)
                checked += 1
    assert checked > 200
    feats = np.arange(12.0).reshape(6, 2)
    arrays = dict(features=feats, srm=np.array([0, 1, 5, -1, 4, 3]), mirror_index=np.array([0, 1, 2, 4, 5]),
                  mirror_features=-feats[[0, 1, 2, 4, 5]])
    keep = np.array([True, False, True, False, False, True])
    x, y = experiment._fit_rows(arrays, "srm", keep, {"mirror": True})
    assert y.tolist() == [0, 5, 3, 8, 3, 5] and np.array_equal(x, np.concatenate([feats[keep], -feats[keep]]))
    assert experiment._fit_rows(arrays, "srm", keep, {})[1].tolist() == [0, 5, 3]
    many = dict(features=np.arange(4000.0)[:, None], srm=np.zeros(4000, np.int64))
    half, quarter = (experiment._fit_rows(many, "srm", np.ones(4000, bool), {"train_fraction": f})[0][:, 0] for f in (0.5, 0.25))
    assert 1800 < len(half) < 2200 and 800 < len(quarter) < 1200 and set(quarter) <= set(half)  # nested subsets
    with pytest.raises(UserError, match="srm_mirror"):
        experiment._fit_rows(dict(features=feats, srm=arrays["srm"]), "srm", keep, {"mirror": True})


def test_building_variants_differ_and_stay_valid():
    v = bld.make_building(bld.variant(CFG["building"], 7))
    assert [r.style for r in v.rooms] != [r.style for r in B.rooms] or v.lighting != B.lighting
    doors = sorted(r.door_x for r in v.rooms)
    assert min(np.diff(doors)) > 1.5
    grid = bld.rasterise(v)
    w = robot.make_world(grid, CFG["robot"]["radius"])
    for lane in bld.lanes(v):  # every lane centre is walkable
        for p in collect.lane_points(lane, 0.5):
            assert w.free(p), (lane.name, p)


def test_every_nav_config_passes_the_key_check():
    """The key schema of rsmp_jax/nav/config.py and the configs of experiments/nav.py move together."""
    from rsmp_jax.nav.config import check_config

    for name in load_attribute(NAV_CONFIGS, "SIZES"):
        check_config(load_config(f"{NAV_CONFIGS}:{name}"), f"nav.py:{name}")


def test_the_committed_topology_template_is_what_its_command_writes(tmp_path):
    """experiments/results/nav/topology.json = `rsmp nav topology --out F` (default config `small`)."""
    from rsmp_jax.nav.experiment import write_topology

    write_topology(load_config(f"{NAV_CONFIGS}:small"), str(tmp_path / "t.json"))
    committed = Path(__file__).resolve().parents[1] / "experiments" / "results" / "nav" / "topology.json"
    assert (tmp_path / "t.json").read_text() == committed.read_text()
