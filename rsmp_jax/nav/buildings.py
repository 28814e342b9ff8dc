"""Many buildings: the user's workflow (collect -> train -> run) in generated buildings, one set of
controller settings chosen on a validation building, one summary table.

    rsmp nav buildings --config experiments/nav.py:buildings --work data/nav/buildings --out experiments/results/nav/buildings

Building 0 is the validation building, 1..n the test buildings (cfg["buildings"]: generator seed,
shapes cycled over the buildings, room counts; optionally validation_building: {"seed", "shape"} of
building 0 instead of the first seed and shape). In each: collect and train as `rsmp nav all` does
(experiment.collect / experiment.train on that building alone), then closed loop: Table 4 (the
nine corridor starts towards the room with the longest approach, goals alternating between its
aisles A and B over the repeats) and Figure 10 (from Room 1's aisle A through every other room in
order, goals alternating B, A, B, ...; the validation building also runs `validation_tours` more of
them and as many reverse tours, from the last room back to Room 1). The validation building runs every candidate override of
cfg["control"] in cfg["buildings"]["control"] with the validation seed and the best (most
successes, then fewest collisions, then the first listed) is written to out/validation.json; the
test buildings run with it on the test seed (runs.seed) only. Each building's results go to
out/b<k>.json and out/b<k>_trajectories.png; out/buildings.md and out/buildings.json summarise all
finished buildings. Collection and heads are cached in work/b<k> and redone when their settings change.
"""

import hashlib
import json
import os
import time
from dataclasses import replace

import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.files import write_text
from rsmp_jax.nav import building as bld
from rsmp_jax.nav import closed_loop, collect, experiment, regions, reports
from rsmp_jax.nav.reports import HEADS
from rsmp_jax.nav.tasks import figure10_tasks, table4_tasks, walkable


def drawn(cfg: dict, k: int) -> tuple:
    """(generator seed, corridor shape) of building k: buildings.seed + k and shapes[k % len(shapes)];
    building 0 (the validation building) from buildings.validation_building when the config gives one."""
    spec = cfg["buildings"]
    if k == 0 and "validation_building" in spec:
        return spec["validation_building"]["seed"], spec["validation_building"]["shape"]
    return spec["seed"] + k, spec["shapes"][k % len(spec["shapes"])]


def building_config(cfg: dict, k: int) -> dict:
    """Building k's config (0: the validation building): bld.generate with drawn(cfg, k)."""
    return bld.generate(cfg["building"], *drawn(cfg, k), tuple(cfg["buildings"]["rooms"]))


def table4_room(b: bld.Building, approach: float) -> int:
    """The room whose door has the longest straight approach along its corridor segment (up to
    `approach` m), the lowest index among ties."""
    def room_for(r):
        u0, u1 = walkable(b, r.host)
        return min(approach, max(u1 - r.door_u, r.door_u - u0))
    best = max(room_for(r) for r in b.rooms)
    return next(r.index for r in b.rooms if room_for(r) >= best - 1e-9)


def tour(b: bld.Building, reverse: bool = False) -> tuple:
    """Figure 10's goals: Rooms 2..n in order (reverse: from Room n, Rooms n-1..1), aisle B in the even
    rooms, A in the odd ones."""
    return tuple((r.aisle_b if r.index % 2 == 0 else r.aisle_a).name for r in (b.rooms[-2::-1] if reverse else b.rooms[1:]))


def nav_config(cfg: dict, bcfg: dict) -> dict:
    """The nav config of one building: its geometry, Table 4 room, no variants."""
    b = bld.make_building(bcfg)
    return dict(cfg, building=bcfg, runs=dict(cfg["runs"], table4_room=table4_room(b, cfg["runs"]["approach"])),
                collect=dict(cfg["collect"], variants=0, variant_loop=False))


COLLECTION_KEYS = ("prm_spacing", "circle_headings", "rr_poses", "none_poses", "srm_spacing", "srm_per_state", "srm_grid")


def _digest(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def prepare(bcfg: dict, work: str, params) -> dict:
    """Collect and train in work (skipped when work/stages.json says they were done with these
    settings). Returns {"collect": s, "train": s} seconds (0 when cached)."""
    path = os.path.join(work, "stages.json")
    done = _read_json(path) if os.path.isfile(path) else {}
    sizes = {k: v for k, v in bcfg["collect"].items() if k in COLLECTION_KEYS}
    want_c = _digest(bcfg["building"], sizes, bcfg["camera"], bcfg["features"], bcfg["jitter"], bcfg["seed"])
    want_t = _digest(want_c, bcfg["heads"], bcfg["split"])
    times = {"collect": 0.0, "train": 0.0}
    if done.get("collect") != want_c:
        t0 = time.time()
        experiment.collect(bcfg, work, params)
        times["collect"] = time.time() - t0
        done = {"collect": want_c}
        write_text(path, json.dumps(done))
    if done.get("train") != want_t:
        t0 = time.time()
        experiment.train(bcfg, work, params)
        times["train"] = time.time() - t0
        write_text(path, json.dumps(dict(done, train=want_t)))
    return times


def building_tasks(bcfg: dict, seed: int, validation: bool = False) -> tuple:
    """(Table 4 tasks, tours): figure10_seeds Room 1 tours; on the validation building (`validation`)
    validation_tours more seeds of it and as many reverse tours from the last room."""
    spec = bcfg["buildings"]
    b = bld.make_building(bcfg["building"])
    t4 = table4_tasks(b, bcfg, spec["table4_seeds"], seed=seed, aisles=("A", "B"))
    n = spec["validation_tours"] if validation else 0
    f10 = figure10_tasks(b, bcfg, spec["figure10_seeds"] + n, goals=tour(b), seed=seed)
    return t4, f10 + (figure10_tasks(b, bcfg, n, goals=tour(b, reverse=True), seed=seed, start=len(b.rooms)) if n else [])


def validation_tasks(b: bld.Building, bcfg: dict, seed: int) -> list:
    """The validation building's extra Table 4 starts: towards each room of buildings.validation_rooms
    (goals alternating between its aisles), named "R<room> <state>"."""
    spec = bcfg["buildings"]
    return [replace(t, name=f"R{room} {t.name}") for room in spec["validation_rooms"]
            for t in table4_tasks(b, bcfg, spec["table4_seeds"], room=room, seed=seed, aisles=("A", "B"))]


def _loop(bcfg: dict, work: str, params, control: dict) -> tuple:
    """(env, models, meta, loop_cfg) of a closed-loop drive in one building with a control override."""
    models, meta, loop_cfg = experiment.loop_setup(bcfg, work, params)
    loop_cfg = dict(loop_cfg, control=dict(bcfg["control"], **control), max_steps=bcfg["buildings"]["max_steps"])
    return experiment.environment(bcfg["building"], bcfg), models, meta, loop_cfg


def drive(bcfg: dict, work: str, params, tasks: list, control: dict, oracle: bool = False, desc: str = None) -> list:
    env, models, meta, loop_cfg = _loop(bcfg, work, params, control)
    perceive = closed_loop.oracle_perception(env["building"]) if oracle else closed_loop.image_perception(env["render"], models, loop_cfg)
    return closed_loop.run(tasks, env, perceive, meta["names"], loop_cfg, desc=desc)


def _read_json(path):
    with open(path) as f:
        return json.load(f)


def _strip(results):
    return [{k: v for k, v in r.items() if k != "trajectory"} for r in results]


def localisations(b: bld.Building, result: dict) -> tuple:
    """(right, made): the run's localisation decisions ("start region X" events) and how many named
    the region the robot truly stood in at that step (event steps count from each goal's start)."""
    right = made = offset = 0
    names = regions.prm_names(b)
    for leg in result["legs"]:
        for t, text in leg["events"]:
            if text.startswith("start region "):
                k = int(regions.semantic_region(b, result["trajectory"][offset + t][None, :2])[0])
                right += k >= 0 and text.split()[2].rstrip(":") == names[k]
                made += 1
        offset += leg["steps"]
    return right, made


def _choose(rows) -> int:
    """Index of the best candidate: most successes, then most right localisations, then fewest
    collisions, then the shortest paths (mean path / shortest of its successful runs), then the
    first listed."""
    keys = [(-sum(r["success"] for r in c["runs"]), -c["localised"][0], sum(r["collisions"] for r in c["runs"]),
             reports.summary(c["runs"])["path_ratio"], i) for i, c in enumerate(rows)]
    return min(keys)[-1]


def validate_building(cfg: dict, work: str, out: str, params, candidates=None):
    """Building 0: collect, train, every control candidate on the validation seed -> out/validation.json.
    Each candidate's runs are kept in work/b0/candidate-<digest>.json; `candidates` (indices into
    buildings.control; default all) are the ones this call drives, so several processes can share
    the candidates. Returns None (and writes nothing) while a candidate has no runs yet."""
    bcfg = nav_config(cfg, building_config(cfg, 0))
    wk = os.path.join(work, "b0")
    times = prepare(bcfg, wk, params)
    seed = cfg["validation"]["seed"]
    t4, f10 = building_tasks(bcfg, seed, validation=True)
    b = bld.make_building(bcfg["building"])
    more = validation_tasks(b, bcfg, seed)
    heads_digest = _read_json(os.path.join(wk, "stages.json"))["train"]
    spec = cfg["buildings"]
    cands = spec["control"]
    paths = [os.path.join(wk, f"candidate-{_digest(over, bcfg['control'], bcfg['buildings'], seed, heads_digest)}.json") for over in cands]
    for i, (over, path) in enumerate(zip(cands, paths)):
        if not os.path.isfile(path) and (candidates is None or i in candidates):
            res = drive(bcfg, wk, params, t4 + more + f10, over, desc=f"validation building, control {over}")
            loc = [sum(v) for v in zip(*(localisations(b, r) for r in res))]
            write_text(path, json.dumps({"control": over, "localised": loc, "runs": _strip(res)}, default=float))
    pending = [i for i, path in enumerate(paths) if not os.path.isfile(path)]
    if pending:
        print(f"validation building: candidates {pending} have no runs yet (drive them with --candidates)")
        return None
    rows = [_read_json(path) for path in paths]
    best = _choose(rows)
    n4 = len(t4) + len(more)
    result = {"chosen": rows[best]["control"], "seed": seed, "times_s": times,
              "candidates": [dict(c, table4=reports.summary(c["runs"][:len(t4)]), table4_more=reports.summary(c["runs"][len(t4):n4]),
                                  figure10=reports.summary(c["runs"][n4:])) for c in rows]}
    write_text(os.path.join(out, "validation.json"), json.dumps(result, indent=1, default=float))
    lines = [f"# Controller settings chosen on the validation building (config `{cfg['name']}`)", "",
             f"Building 0 ({drawn(cfg, 0)[1]}), seed {cfg['validation']['seed']} (the test buildings use "
             f"runs.seed {cfg['runs']['seed']}): Table 4 towards Room {bcfg['runs']['table4_room']} ({len(t4)} episodes), "
             f"towards Rooms {spec['validation_rooms']} ({len(more)}) and Figure 10 tours ({len(f10)}: "
             f"{spec['figure10_seeds'] + spec['validation_tours']} from Room 1, {spec['validation_tours']} reverse from Room "
             f"{len(b.rooms)}) per candidate.", "",
             "Chosen: most successes, then most right localisations (a start region the PRM vote named that the robot "
             "truly stood in), then fewest collisions, then the shortest paths (mean path / shortest over the successful "
             "runs), then the first listed.", "",
             f"| control override | Table 4 success | Table 4, Rooms {spec['validation_rooms']} | Figure 10 success | "
             "right localisations | collisions (all runs) | path / shortest |",
             "|---|---|---|---|---|---|---|"]
    for c in result["candidates"]:
        coll = sum(r["collisions"] for r in c["runs"])
        lines.append(f"| {c['control'] or 'defaults'} | {c['table4']['success']}/{c['table4']['episodes']} | "
                     f"{c['table4_more']['success']}/{c['table4_more']['episodes']} | "
                     f"{c['figure10']['success']}/{c['figure10']['episodes']} | {c['localised'][0]}/{c['localised'][1]} | {coll} | "
                     f"{reports.summary(c['runs'])['path_ratio']:.3f} |")
    lines += ["", f"Chosen: {result['chosen'] or 'defaults'}.", "", "## Failures", ""]
    for c in result["candidates"]:
        lines += [f"{c['control'] or 'defaults'}:", "", reports.failures(c["runs"]) or "none", ""]
    write_text(os.path.join(out, "validation.md"), "\n".join(lines) + "\n")
    return result


def chosen_control(out: str) -> dict:
    """The control override chosen on the validation building (out/validation.json)."""
    path = os.path.join(out, "validation.json")
    if not os.path.isfile(path):
        raise UserError(f"{path}: no validation result; run building 0 (the validation building) first")
    return _read_json(path)["chosen"]


def test_building(cfg: dict, k: int, work: str, out: str, params, control: dict = None) -> dict:
    """Test building k >= 1 with the control chosen on the validation building (or `control`, for a
    comparison) -> out/b<k>.json, PNG."""
    chosen = chosen_control(out) if control is None else control
    bcfg = nav_config(cfg, building_config(cfg, k))
    wk = os.path.join(work, f"b{k}")
    times = prepare(bcfg, wk, params)
    t4, f10 = building_tasks(bcfg, cfg["runs"]["seed"])
    res = drive(bcfg, wk, params, t4 + f10, chosen, desc=f"test building {k}")
    oracle = drive(bcfg, wk, params, t4 + f10, chosen, oracle=True)
    params_eval, meta = experiment.load_heads(wk, params, bcfg["features"], "heads_eval.npz")
    arrays, _ = collect.load_dataset(os.path.join(wk, "dataset.npz"), params, bcfg["features"])
    splits = experiment.splits_of(arrays, bcfg)
    t3 = experiment.table3_rows(arrays, splits, params_eval, bcfg["heads"]["relu_logits"], meta["names"], bcfg["heads"]["protocols"])
    b = bld.make_building(bcfg["building"])
    env = experiment.environment(bcfg["building"], bcfg)
    shape = drawn(cfg, k)[1]
    reports.plot_trajectories(res, env, os.path.join(out, f"b{k}_trajectories.png"),
                              f"Test building {k} ({shape}, {len(b.rooms)} rooms): Table 4 towards Room "
                              f"{bcfg['runs']['table4_room']} (A/B) + the Room 1 tour {' '.join(tour(b))}")
    result = {"building": k, "shape": shape, "rooms": len(b.rooms), "corridors": len(b.corridors), "images": len(arrays["poses"]),
              "control": chosen, "table4_room": bcfg["runs"]["table4_room"], "tour": list(tour(b)), "times_s": times,
              "table4": reports.summary(res[:len(t4)]), "figure10": reports.summary(res[len(t4):]),
              "all": reports.summary(res), "collisions": int(sum(r["collisions"] for r in res)),
              "oracle": reports.summary(oracle), "heads_test_accuracy": {h: t3[h]["accuracy"] for h in HEADS},
              "heads_test_balanced": {h: t3[h]["balanced_accuracy"] for h in HEADS},
              "config": bcfg["building"], "runs": _strip(res)}
    write_text(os.path.join(out, f"b{k}.json"), json.dumps(result, indent=1, default=float))
    return result


def trace(cfg: dict, k: int, task: str, work: str, out: str, params, control: dict = None) -> str:
    """Building k's task named `task` (k = 0: the validation seed; else the test seed runs.seed; a
    Table 4 start state, or the Figure 10 tour's name; "NAME#K": the K-th of the tasks so named,
    e.g. the tour's second seed; default the first) driven alone with `control` (default: the
    one chosen on the validation building, chosen_control(out)), every step's
    perception logged next to the truth -> out/trace-b<k>-<task>.md; returns the path. Columns: the
    pose, the true semantic and rotation region (regions.py), the PRM's top class, the 3RM's two
    most probable classes and the SRM's top class, with their probabilities."""
    bcfg = nav_config(cfg, building_config(cfg, k))
    wk = os.path.join(work, f"b{k}")
    t4, f10 = building_tasks(bcfg, cfg["validation"]["seed"] if k == 0 else cfg["runs"]["seed"], validation=k == 0)
    name, _, nth = task.partition("#")
    same = [t for t in t4 + f10 if t.name == name]
    if not same:
        raise UserError(f"nav trace: building {k} has no task {name!r} (tasks: {', '.join(dict.fromkeys(t.name for t in t4 + f10))})")
    index = int(nth) if nth.isdigit() else 0 if nth else 1
    if not 1 <= index <= len(same):
        raise UserError(f"nav trace: {task!r}: building {k} has {len(same)} task(s) named {name!r}; "
                        f"pick one as {name}#1 .. {name}#{len(same)}")
    picked = [same[index - 1]]
    control = chosen_control(out) if control is None else control
    env, models, meta, loop_cfg = _loop(bcfg, wk, params, control)
    b, names, rows = env["building"], meta["names"], []
    perceive = closed_loop.image_perception(env["render"], models, loop_cfg)
    prm_names, rrm_names = regions.prm_names(b), regions.rrm_names(b)

    def logged(poses):
        probs = perceive(poses)
        pose, p = poses[0], {h: v[0] for h, v in probs.items()}
        where = int(regions.semantic_region(b, pose[None, :2])[0])
        r2 = np.argsort(p["rrm"])[::-1][:2]
        rows.append(f"| {len(rows)} | {pose[0]:.2f} | {pose[1]:.2f} | {np.rad2deg(pose[2]):.0f} | "
                    f"{prm_names[where] if where >= 0 else 'outside'} | {rrm_names[int(regions.rotation_region(b, pose[None])[0])]} | "
                    + " | ".join(f"{names[h][int(i)]} {p[h][int(i)]:.2f}" for h, i in
                                 (("prm", np.argmax(p["prm"])), ("rrm", r2[0]), ("rrm", r2[1]), ("srm", np.argmax(p["srm"])))) + " |")
        return probs

    (res,) = closed_loop.run(picked, env, logged, names, loop_cfg)
    events = "; ".join(f"goal {leg['goal']}: " + ", ".join(f"t{t} {e}" for t, e in leg["events"]) for leg in res["legs"])
    lines = [f"# Trace: building {k}, task {task}, control {control or 'defaults'} (config `{cfg['name']}`)", "",
             f"Task {picked[0].name}, seed {picked[0].seed} ({index} of {len(same)} so named). "
             f"Success: {res['success']}; {res['steps']} steps, {res['collisions']} blocked. Decisions (steps count from "
             f"each goal's start): {events}.", "",
             "| step | x | y | yaw deg | true region | true rotation region | PRM top | 3RM top | 3RM second | SRM top |",
             "|---|---|---|---|---|---|---|---|---|---|"] + rows
    path = os.path.join(out, f"trace-b{k}-{name.replace('>', '').replace('-', '')}{f'-{index}' if index > 1 else ''}.md")
    write_text(path, "\n".join(lines) + "\n")
    return path


def summary_table(cfg: dict, out: str) -> str:
    """out/buildings.md (and .json) from the finished out/b<k>.json files; returns the text."""
    spec = cfg["buildings"]
    rows = [_read_json(os.path.join(out, f"b{k}.json")) for k in range(1, spec["test"] + 1)
            if os.path.isfile(os.path.join(out, f"b{k}.json"))]
    val = _read_json(os.path.join(out, "validation.json")) if os.path.isfile(os.path.join(out, "validation.json")) else {}
    lines = [f"# Many buildings (config `{cfg['name']}`): collect -> train -> run in each", "",
             f"{len(rows)} of {spec['test']} test buildings finished. Controller settings chosen on validation building 0: "
             f"{val.get('chosen', 'not run') or 'defaults'} (`validation.md`). Target: 95 % success over all Table 4 and "
             "Figure 10 runs of each test building. Success = every goal of the episode reached (the controller stops and "
             "the robot stands in the goal region). Collisions: blocked robot steps, summed over the building's runs.", ""]
    driven = sorted({json.dumps(r["control"], sort_keys=True) for r in rows} - {json.dumps(val.get("chosen"), sort_keys=True)})
    if driven:
        lines += [f"Not the validation choice: rows driven with {', '.join(driven)} (a comparison).", ""]
    lines += [
             "| building | shape | rooms | images | Table 4 (A/B goals) | Figure 10 (tour) | all runs | success % | target met | "
             "collisions | path / shortest | oracle success | PRM / 3RM / SRM test accuracy % |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        a, t4, f10, o = r["all"], r["table4"], r["figure10"], r["oracle"]
        acc = " / ".join(f"{100 * r['heads_test_accuracy'][h]:.1f}" for h in HEADS)
        lines.append(f"| {r['building']} (`b{r['building']}_trajectories.png`) | {r['shape']} | {r['rooms']} | {r['images']} | "
                     f"{t4['success']}/{t4['episodes']} | {f10['success']}/{f10['episodes']} | {a['success']}/{a['episodes']} | "
                     f"{100 * a['success_rate']:.0f} | {'yes' if a['success_rate'] >= 0.95 else 'no'} | {r['collisions']} | "
                     f"{a['path_ratio']:.2f} | {o['success']}/{o['episodes']} | {acc} |")
    if rows:
        tot = sum(r["all"]["success"] for r in rows), sum(r["all"]["episodes"] for r in rows)
        lines += ["", f"Over all test buildings: {tot[0]}/{tot[1]} episodes ({100 * tot[0] / max(1, tot[1]):.0f} %); "
                  f"{sum(r['all']['success_rate'] >= 0.95 for r in rows)} of {len(rows)} buildings reach 95 %."]
    fails = reports.failures([dict(run, task=f"b{r['building']} {run['task']}") for r in rows for run in r["runs"]])
    lines += ["", "## Failures (last decisions before the stop)", "", fails or "none"]
    text = "\n".join(lines) + "\n"
    write_text(os.path.join(out, "buildings.md"), text)
    write_text(os.path.join(out, "buildings.json"), json.dumps(
        {"validation": {k: v for k, v in val.items() if k != "candidates"},
         "buildings": [{k: v for k, v in r.items() if k != "runs"} for r in rows]}, indent=1, default=float))
    return text


def run(cfg: dict, work: str, out: str, params=None, only=None, prepare_only: bool = False, candidates=None,
        control: dict = None) -> str:
    """Buildings `only` (default all: 0 = validation, then the test buildings), then the summary
    table. prepare_only: just collect and train in them (no closed loop; needs no validation result).
    candidates: the validation building's control candidates this call drives (validate_building).
    control: drive the test buildings with it instead of the validation choice (a comparison)."""
    params = params or experiment.feature_params(cfg)
    ks = range(cfg["buildings"]["test"] + 1) if only is None else only
    for k in ks:
        if not 0 <= k <= cfg["buildings"]["test"]:
            raise UserError(f"nav buildings: building {k} is not 0 (validation) .. {cfg['buildings']['test']}")
        if prepare_only:
            prepare(nav_config(cfg, building_config(cfg, k)), os.path.join(work, f"b{k}"), params)
        elif k == 0:
            validate_building(cfg, work, out, params, candidates)
        else:
            test_building(cfg, k, work, out, params, control)
    return summary_table(cfg, out)
