"""Object-goal navigation (rsmp_jax.objectnav): SPL by hand, the planner against a slow Dijkstra, and
one short episode end to end (camera -> accumulated map -> plan -> actions) in a hand-built room."""

import heapq
import json
import math

import numpy as np
import pytest

from rsmp_jax.classes import ID
from rsmp_jax.errors import UserError
from rsmp_jax.mapping.config import MapConfig
from rsmp_jax.objectnav.agent import Row, decide, lookahead, move, position_key, refused_at, run_episode, stalled, steer
from rsmp_jax.objectnav.episodes import read_episodes
from rsmp_jax.objectnav.goals import Goal
from rsmp_jax.objectnav.geodesic import distance_field, path_from
from rsmp_jax.objectnav.metrics import paired, spl, summarise
from rsmp_jax.objectnav.report import decided
from rsmp_jax.sim.materials import MATERIAL
from rsmp_jax.sim.render import Camera
from rsmp_jax.sim.scene import Scene

RULES = dict(success_m=1.0, min_start_m=3.0, max_steps=40, agent_radius_m=0.18, forward_m=0.25, turn_deg=30)
AGENT = dict(predict_every=10, look_around=0, confirm_p=0.5, stop_m=0.8, goal_p=0.2, distance_weight=0.05,
             uncertainty_weight=1.0, suppress_m=1.0, give_up_after=20, occupied_observed=0.5, occupied_predicted=0.7,
             inflate_m=0.2, frontier_min_m=1.0, visited_m=1.0, lookahead_m=0.5)


def test_spl_by_hand():
    assert spl(True, 2.2, 2.5) == pytest.approx(0.88)
    assert spl(True, 2.2, 2.0) == 1.0       # never above 1
    assert spl(False, 2.2, 2.5) == 0.0
    s = summarise([{"success": True, "spl": 0.5, "final_m": 0.5, "steps": 10},
                   {"success": False, "spl": 0.0, "final_m": 3.5, "steps": 30}])
    assert s["success"]["mean"] == 0.5 and s["success"]["ci95"] == pytest.approx(1.96 * 0.5)


def test_paired_differences_by_hand():
    first = [{"id": e, "success": ok, "spl": v} for e, ok, v in (("a", True, 0.5), ("b", False, 0.0), ("c", True, 0.9))]
    second = [{"id": e, "success": ok, "spl": v} for e, ok, v in (("a", True, 0.7), ("b", True, 0.4), ("c", False, 0.0))]
    d = paired(first, second)
    # success differences 0, +1, -1: mean 0, sample std 1; SPL differences 0.2, 0.4, -0.9: mean -0.1, std 0.7
    assert d["success"]["mean"] == 0.0 and d["success"]["ci95"] == pytest.approx(1.96 / math.sqrt(3))
    assert d["spl"]["mean"] == pytest.approx(-0.1) and d["spl"]["ci95"] == pytest.approx(1.96 * 0.7 / math.sqrt(3))
    assert (d["only_first"], d["only_second"], d["episodes"]) == (1, 1, 3)
    assert decided(d["spl"], 3) == "no" and decided({"mean": 0.5, "ci95": 0.1}, 3) == "yes"
    one = paired(first[:1], second[:1])  # one episode: ci95 0, yet nothing is decided
    assert one["spl"]["ci95"] == 0.0 and decided(one["spl"], one["episodes"]) == "no"
    with pytest.raises(ValueError):
        paired(first, second[::-1])


def slow_dijkstra(free, source, cell_m):
    h, w = free.shape
    dist = np.full(free.shape, np.inf)
    dist[source] = 0.0
    heap = [(0.0, source)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < h and 0 <= cc < w and free[rr, cc]:
                    if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                        continue  # no corner cutting
                    nd = d + cell_m * math.hypot(dr, dc)
                    if nd < dist[rr, cc] - 1e-12:
                        dist[rr, cc] = nd
                        heapq.heappush(heap, (nd, (rr, cc)))
    return dist


def test_distance_field_matches_a_slow_dijkstra_and_paths_follow_it():
    rng = np.random.default_rng(0)
    free = rng.random((23, 31)) > 0.3
    free[4, 5] = True
    sources = np.zeros_like(free)
    sources[4, 5] = True
    field, predecessors = distance_field(free, sources, 0.1, with_predecessors=True)
    np.testing.assert_allclose(field, slow_dijkstra(free, (4, 5), 0.1), atol=1e-9)
    cell = np.unravel_index(np.argmax(np.where(np.isfinite(field), field, -1)), field.shape)
    path = path_from(predecessors, cell)
    assert path[0] == (4, 5) and path[-1] == tuple(cell)
    steps = sum(0.1 * math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(path, path[1:]))
    assert steps == pytest.approx(field[cell])


def test_steer_turns_towards_the_waypoint_and_skips_refused_headings():
    assert steer(np.array([0.0, 0.0, 0.0]), (1.0, 0.1), RULES) == "forward"
    assert steer(np.array([0.0, 0.0, 0.0]), (0.0, 1.0), RULES) == "left"
    assert steer(np.array([0.0, 0.0, 0.0]), (0.0, -1.0), RULES) == "right"
    assert steer(np.array([0.0, 0.0, 0.0]), (1.0, 0.1), RULES, refused={0}) == "left"


def test_a_blocked_forward_move_slides_along_the_wall_or_stops_at_contact():
    nav = np.ones((40, 40), bool)  # 2 m x 2 m of 0.05 m cells, a wall from y = 1.5 m
    nav[30:] = False
    pose, blocked = move(nav, 0.05, np.array([1.0, 1.0, 0.0]), "forward", RULES)
    np.testing.assert_allclose(pose, [1.25, 1.0, 0.0])
    assert blocked is None
    # head-on from y = 1.41: samples every 0.025 m, y = 1.485 the last free one; nothing to slide
    pose, blocked = move(nav, 0.05, np.array([1.0, 1.41, math.pi / 2]), "forward", RULES)
    np.testing.assert_allclose(pose, [1.0, 1.485, math.pi / 2], atol=1e-9)
    assert blocked == pytest.approx(0.1)
    # at 45 degrees: straight to s = 0.125 m (y = 1.4984), then the 0.125 m left slides its x part along the wall
    pose, blocked = move(nav, 0.05, np.array([1.0, 1.41, math.pi / 4]), "forward", RULES)
    h = 0.125 * math.sqrt(0.5)
    np.testing.assert_allclose(pose, [1.0 + 2 * h, 1.41 + h, math.pi / 4], atol=1e-9)
    assert blocked == pytest.approx(0.15)


def test_the_steering_point_is_measured_along_the_path():
    corner = np.array([[0, 0], [0.1, 0], [0.2, 0], [0.3, 0], [0.3, 0.1], [0.3, 0.2], [0.3, 0.3], [0.3, 0.4]])
    np.testing.assert_allclose(lookahead(corner, 0.5), [0.3, 0.2])  # as the crow flies it would be [0.3, 0.4]
    np.testing.assert_allclose(lookahead(corner, 2.0), [0.3, 0.4])


def test_refused_headings_are_forgotten_once_every_heading_is_refused():
    pose = np.array([1.0, 2.0, math.radians(8)])
    every = {(8 + 30 * k) % 360 for k in range(12)}
    refused = {position_key(pose): set(every - {98})}
    assert refused_at(refused, pose, RULES) == every - {98}
    assert steer(pose, (1.0, -5.0), RULES, refused_at(refused, pose, RULES)) == "left"  # only 98 degrees is left
    refused[position_key(pose)].add(98)
    assert refused_at(refused, pose, RULES) == frozenset() and position_key(pose) not in refused
    assert steer(pose, (1.0, -5.0), RULES, refused_at(refused, pose, RULES)) == "right"


def test_bump_marks_that_wall_the_agent_in_are_ignored_for_a_plan():
    config = MapConfig(canvas_size=40)
    rr, cc = np.ogrid[:40, :40]
    ring = np.abs(np.hypot(rr - 20, cc - 20) - 3) < 0.75  # bump marks all round the agent's cell (20, 20)
    target = np.zeros((40, 40))
    target[20, 35] = 1.0
    belief = (np.ones((40, 40)), target, np.ones((40, 40), bool), np.ones((40, 40), bool), None)
    kinds = {}
    action = decide(np.array([2.0, 2.0, -math.pi / 2]), 0, belief, ring, np.zeros((40, 40), bool), frozenset(), {},
                    np.array([2.0, 2.0, 0.0]), AGENT, RULES, config, kinds)
    assert ring.sum() > 8 and kinds == {"target": 1} and action == "forward"  # the target lies towards -y


def test_a_predicted_goal_is_dropped_after_decisions_without_progress():
    config = MapConfig(canvas_size=40)  # 4 m of 0.1 m cells around origin (2, 2)
    origin, agent = np.array([2.0, 2.0, 0.0]), (20, 20)
    rr, cc = np.ogrid[:40, :40]
    seen = np.hypot(rr - agent[0], cc - agent[1]) <= 5
    score = np.full((40, 40), -np.inf)
    score[20, 38] = 0.9  # an unseen predicted target 1.8 m away
    belief = (np.ones((40, 40)), np.zeros((40, 40)), seen, np.ones((40, 40), bool), score)
    settings, suppressed, memory, kinds = {**AGENT, "give_up_after": 3}, np.zeros((40, 40), bool), {}, {}
    for _ in range(5):  # standing still: no progress
        decide(np.array([2.0, 2.0, 0.0]), 0, belief, np.zeros((40, 40), bool), suppressed, frozenset(), memory,
               origin, settings, RULES, config, kinds)
    assert kinds == {"predicted": 4, "frontier": 1} and suppressed[20, 38]
    memory = {}  # getting a canvas cell nearer every decision keeps it
    assert not any(stalled(memory, Goal("predicted", (0, 0), (20, 38)), 1.8 - 0.15 * i, 3, 0.1) for i in range(8))
    assert [stalled(memory, Goal("predicted", (0, 0), (20, 38)), 0.7, 3, 0.1) for _ in range(3)] == [0, 0, 1]


def room_with_a_chair():
    """A 5 m x 2 m room (0.05 m cells, walls 0.1 m) with a 0.4 m chair whose near face is at x = 3.6 m."""
    res, h, w = 0.05, 40, 100
    labels = np.full((h, w), ID["free_space"], np.uint8)
    heights = np.zeros((h, w), np.float32)
    labels[:2], labels[-2:], labels[:, :2], labels[:, -2:] = (ID["structure"],) * 4
    heights[labels == ID["structure"]] = 2.6
    labels[16:24, 72:80], heights[16:24, 72:80] = ID["chair"], 0.9
    material = np.full((h, w), MATERIAL["floor"], np.int32)
    return Scene(labels=labels, heights=heights, material=material, resolution=res, seed=-1)


@pytest.mark.parametrize("kind", ["partial", "oracle"])
def test_one_short_episode_end_to_end(kind):
    # Start at x = 0.41 m, 3.19 m before the chair, facing it: after 9 moves it is 0.94 m away (the agent stops
    # from 0.8 m, +- a 0.1 m map cell), after 10 at 0.69 m: it stops there, so path 2.5 m, 10 forwards + stop =
    # 11 actions, at x = 2.91 m, whose scene cell's centre 2.925 m is 0.70 m from the chair's first cells'
    # centres (3.625 m): final 0.70 m, a success. Shortest (given): 2.2 m, so SPL = 2.2 / max(2.2, 2.5) = 0.88.
    episode = {"id": "hand-0", "split": "val", "scene_seed": -1, "target": "chair", "start": [0.41, 1.0, 0.0],
               "shortest_m": 2.2}
    record = run_episode(room_with_a_chair(), episode, Row(kind, kind), AGENT, RULES, MapConfig(canvas_size=80),
                         Camera(width=64, height=64))
    assert record["stopped"] and record["success"]
    assert record["steps"] == 11 and record["path_m"] == pytest.approx(2.5) and record["bumps"] == 0
    assert record["final_m"] == pytest.approx(0.70)
    assert record["spl"] == pytest.approx(0.88)
    assert len(record["poses"]) == 11 and json.dumps(record)


def test_a_bad_episode_list_is_one_user_error(tmp_path):
    path = tmp_path / "episodes.json"
    path.write_text(json.dumps({"episodes": [{"id": "x", "split": "train", "scene_seed": 1, "target": "chair",
                                              "start": [0, 0, 0], "shortest_m": 1.0}]}))
    with pytest.raises(UserError, match="episodes.json: episode 0"):
        read_episodes(path)
    path.write_text("{")
    with pytest.raises(UserError, match="not a readable JSON"):
        read_episodes(path)


def test_a_folder_refuses_its_shipped_rows_once_another_model_is_installed(tmp_path, monkeypatch):
    from rsmp_jax.eval import shipped
    from rsmp_jax.objectnav.runner import claim

    settings = dict(name="t", split="val", episodes=1, rules=RULES, agent=AGENT, mapping={}, episode_lists={},
                    rows={"oracle": "oracle", "m5": "shipped"})
    monkeypatch.setattr(shipped, "installed_run", lambda: "cpu-m5-s0")
    claim(tmp_path, settings)
    assert json.loads((tmp_path / "run.json").read_text())["shipped"] == "cpu-m5-s0"
    monkeypatch.setattr(shipped, "installed_run", lambda: "cpu-m0-s5")
    for rows in ({"m5": "shipped"}, {"new": "shipped"}):
        with pytest.raises(UserError, match="rows m5 ran with the shipped model of run cpu-m5-s0.*cpu-m0-s5's"):
            claim(tmp_path, {**settings, "rows": rows})
    claim(tmp_path, {**settings, "rows": {"oracle": "oracle", "m0": "run:runs/x"}})  # rows of other models: fine
    recorded = json.loads((tmp_path / "run.json").read_text())
    assert recorded["shipped"] == "cpu-m5-s0" and set(recorded["rows"]) == {"oracle", "m5", "m0"}


def test_a_config_gives_its_own_agent_settings_and_refuses_to_run_without_rows(tmp_path):
    from rsmp_jax.configs import load_config
    from rsmp_jax.objectnav.runner import run_folder

    val, chooser = (load_config(f"experiments/objectnav.py:{name}") for name in ("val", "val_uncertainty0"))
    assert val["agent"]["uncertainty_weight"] == 1.0 and chooser["agent"]["uncertainty_weight"] == 0.0
    assert {k: v for k, v in chooser["agent"].items() if k != "uncertainty_weight"} == \
        {k: v for k, v in val["agent"].items() if k != "uncertainty_weight"}
    with pytest.raises(UserError, match="has no rows: give them with --row"):
        run_folder(chooser, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def _folder(path, agent, rows, rules=RULES):
    """An objectnav output folder with run.json and one record per (row, episode), success = row index parity."""
    (path / "records").mkdir(parents=True)
    (path / "run.json").write_text(json.dumps(dict(name="t", split="val", episodes=2, rules=rules, agent=agent,
                                                   mapping={}, episode_lists={}, rows=rows)))
    for i, row in enumerate(rows):
        (path / "records" / row).mkdir()
        for e in ("val-1-0", "val-1-1"):
            (path / "records" / row / f"{e}.json").write_text(json.dumps(
                dict(id=e, row=row, target="chair", success=bool(i % 2), spl=0.5 * (i % 2), steps=10, final_m=1.0,
                     path_m=2.5, shortest_m=2.0)))


def test_report_with_another_folder_joins_its_rows_and_names_their_agent(tmp_path):
    from rsmp_jax.objectnav.agent import PHASES
    from rsmp_jax.objectnav.report import joined_records, summary_tables

    _folder(tmp_path / "a", AGENT, {"oracle": "oracle", "ensemble": "ensemble:x,y"})
    _folder(tmp_path / "b", {**AGENT, "uncertainty_weight": 0.0}, {"ensemble": "ensemble:x,y"})
    config, records = joined_records(tmp_path / "a", [tmp_path / "b"])
    assert list(records) == ["oracle", "ensemble", "ensemble@b"] and config["joined"] == [str(tmp_path / "b")]
    assert config["rows"]["ensemble@b"] == "ensemble:x,y (agent: uncertainty_weight 0.0)"
    summary = {row: {"overall": {"episodes": 2, **{m: {"mean": 0.0, "ci95": 0.0} for m in ("success", "spl",
                                                                                          "final_m", "steps")}},
                     "by_target": {}, "seconds_per_step": dict.fromkeys(PHASES, 0.0)} for row in records}
    assert "| ensemble@b | `ensemble:x,y` (agent: uncertainty_weight 0.0) |" in summary_tables(config, summary, {})
    _folder(tmp_path / "c", AGENT, {"partial": "partial"}, rules={**RULES, "max_steps": 100})
    with pytest.raises(UserError, match="--with .*c: its rules differs"):
        joined_records(tmp_path / "a", [tmp_path / "c"])
