"""Generated buildings (bends, branches), their labels, topology and plans, and `rsmp nav buildings`
end to end on the smoke config (rsmp_jax/nav/building.py, regions.py, topology.py, buildings.py)."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from rsmp_jax.configs import load_config
from rsmp_jax.errors import UserError
from rsmp_jax.nav import building as bld
from rsmp_jax.nav import buildings, closed_loop, collect, efficientnet, regions, robot, topology
from rsmp_jax.nav.tasks import figure10_tasks, table4_tasks

NAV_CONFIGS = Path(__file__).resolve().parents[1] / "experiments" / "nav.py"
CFG = load_config(f"{NAV_CONFIGS}:smoke")


@pytest.fixture(scope="module", params=bld.SHAPES)
def generated(request):
    b = bld.make_building(bld.generate(CFG["building"], 11, request.param))
    return request.param, b, robot.make_world(bld.rasterise(b), CFG["robot"]["radius"])


def test_generated_buildings_have_their_shape_and_walkable_lanes(generated):
    shape, b, world = generated
    assert [c.joint for c in b.corridors] == {"straight": [""], "L": ["", "bend"], "T": ["", "branch"]}[shape]
    assert 4 <= len(b.rooms) <= 6 and len({r.look for r in b.rooms}) == len(b.rooms)
    for lane in bld.lanes(b):  # every lane centre is walkable and in its own region (or its parent corridor's)
        for p in collect.lane_points(lane, 0.5):
            assert world.free(p), (shape, lane.name, p)
    names = regions.prm_names(b)
    for r in b.rooms:  # the middle of each aisle is labelled with it
        for lane in (r.aisle_a, r.aisle_b):
            mid = (np.asarray(lane.start) + np.asarray(lane.end)) / 2 if lane is r.aisle_b else np.asarray(lane.end) - lane.direction()
            assert names[regions.semantic_region(b, mid)] == lane.name
    doors = {}
    for d in bld.connections(b)[0]:
        doors.setdefault(d.host.name, []).append(d.along)
    for along in doors.values():  # rotation windows never overlap along a corridor
        assert len(along) < 2 or np.min(np.diff(sorted(along))) >= 1.8
    # each rotation region's centre, at its heading, is labelled as that region
    for k, reg in enumerate(regions.rotation_regions(b)):
        assert regions.rotation_region(b, np.array([*reg.centre, reg.heading])) == k, reg.name


def test_generated_topology_round_trips_and_its_plans_cross_the_junctions(generated, tmp_path):
    shape, b, _ = generated
    g = topology.build_graph(b)
    path = tmp_path / "t.json"
    path.write_text(topology.topology_json(topology.building_spec(b)))
    h = topology.load_topology(str(path))
    assert h == g and topology.rrm_class_names(h) == regions.rrm_names(b)
    rooms = [n for n in g.nodes if n not in g.corridors]
    for start in g.nodes:
        for goal in rooms:
            if goal != start:
                plan = topology.make_plan(g, start, goal)
                assert plan.regions[0] == start and plan.regions[-1] == goal and not plan.legs[-1].expect
    if shape != "straight":  # a room on the second segment, from a room on the first: through the joint
        second = next(r for r in b.rooms if r.host == 1)
        first = next(r for r in b.rooms if r.host == 0)
        plan = topology.make_plan(g, first.aisle_a.name, second.aisle_b.name)
        assert plan.regions == (first.aisle_a.name, "C1", "C2", second.aisle_a.name, second.aisle_b.name)


def test_oracle_closed_loop_reaches_both_aisles_across_the_junction(generated):
    """Ground-truth perception: geometry, labels, planner and controller agree in every shape."""
    shape, b, world = generated
    env = {"building": b, "world": world}
    names = {"prm": regions.prm_names(b), "rrm": regions.rrm_names(b), "srm": regions.SRM_NAMES}
    target = max(b.rooms, key=lambda r: r.host).index
    t4 = [t for t in table4_tasks(b, CFG, 2, room=target, aisles=("A", "B")) if t.name == "PLOR"]
    tour = tuple((r.aisle_b if r.index % 2 == 0 else r.aisle_a).name for r in b.rooms[1:])
    assert buildings.tour(b) == tour and buildings.tour(b, reverse=True) == tuple(
        (r.aisle_b if r.index % 2 == 0 else r.aisle_a).name for r in b.rooms[-2::-1])
    back = figure10_tasks(b, CFG, 1, goals=buildings.tour(b, reverse=True), start=len(b.rooms))
    assert back[0].name.startswith(f"R{len(b.rooms)}->") and back[0].goals[-1] == b.room(1).aisle_a.name
    assert regions.prm_names(b)[regions.semantic_region(b, np.array(back[0].start[:2]))] == b.rooms[-1].aisle_a.name
    tasks = t4 + figure10_tasks(b, CFG, 1, goals=tour) + back
    loop = dict(control=CFG["control"], robot=CFG["robot"], max_steps=500)
    res = closed_loop.run(tasks, env, closed_loop.oracle_perception(b), names, loop)
    assert [r["goals"][-1][-1] for r in res[:2]] == ["A", "B"]
    assert all(r["success"] and r["collisions"] == 0 for r in res), [r["legs"][-1] for r in res if not r["success"]]
    # every ground-truth localisation is right (one per goal: relocalise is on); a wrong name is counted wrong
    assert [buildings.localisations(b, r) for r in res] == [(len(r["goals"]),) * 2 for r in res]
    wrong = dict(res[0], legs=[dict(res[0]["legs"][0], events=[(0, "start region R1A: plan R1A")])])
    assert buildings.localisations(b, wrong) == (0, 1)  # the Table 4 start stands in a corridor segment


def test_validation_tasks_start_on_each_extra_rooms_segment(generated):
    shape, b, _ = generated
    cfg = dict(CFG, buildings=dict(CFG["buildings"], validation_rooms=[1, 2], validation_tours=2),
               building=bld.generate(CFG["building"], 11, shape))
    t4, tours = buildings.building_tasks(cfg, 50)
    t4v, tours_v = buildings.building_tasks(cfg, 50, validation=True)
    n = cfg["buildings"]["figure10_seeds"]
    assert t4v == t4 and tours_v[:n] == tours and len(tours_v) == n + 4
    assert [t.name[:3] for t in tours_v[n:]] == ["R1-", "R1-", f"R{len(b.rooms)}-", f"R{len(b.rooms)}-"]
    tasks = buildings.validation_tasks(b, cfg, 50)
    assert len(tasks) == 2 * 9 * cfg["buildings"]["table4_seeds"] and tasks[0].name == "R1 PLOR" and tasks[9].name == "R2 PLOR"
    names = regions.prm_names(b)
    for room, chunk in ((b.room(1), tasks[:9]), (b.room(2), tasks[9:])):
        assert {t.goals for t in chunk} == {(room.aisle_a.name,), (room.aisle_b.name,)}
        assert {names[regions.semantic_region(b, np.array(t.start[:2]))] for t in chunk} == {b.corridors[room.host].lane.name}


def test_validation_building_can_be_given_its_own_seed_and_shape():
    spec = CFG["buildings"]
    assert buildings.building_config(CFG, 0) == bld.generate(CFG["building"], spec["seed"], spec["shapes"][0], tuple(spec["rooms"]))
    own = dict(CFG, buildings=dict(spec, validation_building=dict(seed=306, shape="L")))
    assert buildings.building_config(own, 0) == bld.generate(CFG["building"], 306, "L", tuple(spec["rooms"]))
    assert buildings.drawn(own, 0) == (306, "L") and buildings.drawn(own, 1) == buildings.drawn(CFG, 1) == (spec["seed"] + 1, spec["shapes"][1])
    assert buildings.building_config(own, 1) == buildings.building_config(CFG, 1)  # the test buildings stay


def test_bad_layouts_are_refused():
    cfg = bld.generate(CFG["building"], 11, "T")
    clash = dict(cfg, rooms=cfg["rooms"] + [dict(cfg["rooms"][0])])
    with pytest.raises(UserError, match="overlap"):
        bld.make_building(clash)
    with pytest.raises(UserError, match="corridors\\[1\\] needs parent"):
        bld.make_building(dict(cfg, corridors=[cfg["corridors"][0], dict(length=5.0)]))
    with pytest.raises(UserError, match="unknown shape"):
        bld.generate(CFG["building"], 1, "Z")


def test_buildings_driver_on_the_smoke_config(tmp_path):
    params = efficientnet.load_params()
    work, out = str(tmp_path / "work"), str(tmp_path / "out")
    with pytest.raises(UserError, match="no validation result"):
        buildings.run(CFG, work, out, params, only=[1])
    # the validation candidates shared between calls (processes): nothing is chosen while one has no runs
    buildings.run(CFG, work, out, params, only=[0], candidates=[0])
    assert not os.path.exists(os.path.join(out, "validation.json"))
    text = buildings.run(CFG, work, out, params)
    val = json.load(open(os.path.join(out, "validation.json")))
    assert val["chosen"] in CFG["buildings"]["control"] and len(val["candidates"]) == len(CFG["buildings"]["control"])
    assert all(0 <= c["localised"][0] <= c["localised"][1] for c in val["candidates"])
    row = json.load(open(os.path.join(out, "b1.json")))
    n = 9 * CFG["buildings"]["table4_seeds"] + CFG["buildings"]["figure10_seeds"]
    assert row["all"]["episodes"] == n == len(row["runs"]) and row["control"] == val["chosen"]
    assert row["all"]["success"] == row["table4"]["success"] + row["figure10"]["success"]
    assert row["collisions"] == sum(r["collisions"] for r in row["runs"])
    assert f"| {row['table4']['success']}/9 | {row['figure10']['success']}/1 | {row['all']['success']}/{n} |" in text
    assert os.path.getsize(os.path.join(out, "b1_trajectories.png")) > 0
    # rows driven with another control than the validation choice (a comparison) say so
    other = CFG["buildings"]["control"][1 - CFG["buildings"]["control"].index(val["chosen"])]
    json.dump(dict(row, control=other), open(os.path.join(out, "b1.json"), "w"))
    assert f"Not the validation choice: rows driven with {json.dumps(other, sort_keys=True)}" in buildings.summary_table(CFG, out)
    # one task driven alone with each step's perception logged beside the truth
    path = buildings.trace(CFG, 1, "PCOC", work, out, params)
    lines = open(path).read().splitlines()
    steps = [line for line in lines if line.startswith("| ") and line.split("|")[1].strip().isdigit()]
    assert f"{len(steps)} steps" in lines[2] and steps[0].split("|")[5].strip() == "C"
    with pytest.raises(UserError, match="no task 'nope'"):
        buildings.trace(CFG, 1, "nope", work, out, params)
    with pytest.raises(UserError, match="has 1 task\\(s\\) named 'PCOC'; pick one as PCOC#1 .. PCOC#1"):
        buildings.trace(CFG, 1, "PCOC#2", work, out, params)  # tours repeat a name over seeds: NAME#K picks one
    # a second run finds the collection and heads cached
    assert buildings.prepare(buildings.nav_config(CFG, buildings.building_config(CFG, 1)), os.path.join(work, "b1"), params) == \
        {"collect": 0.0, "train": 0.0}
