"""An output folder of rows x episodes, resumable: nothing finished is lost on a kill.

    run_folder(config, out, rows=None, progress=True)   # `rsmp objectnav run`; again = resume
    resume_folder(out)                                   # `rsmp objectnav resume`: the folder's own settings

OUT/run.json holds the config (with the rows) of the folder; a later run with other rules, agent,
mapping or episode lists, or another spec for a row already there, is refused (UserError naming the
first difference); rows may be added (run.json then lists them all) and the episode count changed. A
folder with "shipped" rows records which run the shipped model was ("shipped": its run name) and refuses
to run them once another model is installed (their records would mix two models). Each finished
episode is one record, OUT/records/<row>/<episode id>.json, written atomically (rsmp_jax.files), so a
kill loses at most the episodes in flight and a re-run skips the finished ones. Episodes go house by house (one scene
generation a house), every row of an episode before the next episode, so a partial folder has the
same episodes for every row. The folder's lock (rsmp_jax.locks) keeps a second writer out.
Row specs (plain strings): "partial", "oracle", "shipped", "run:DIR", "ensemble:DIR,DIR,...".
"""

import json
from pathlib import Path

from tqdm import tqdm

from rsmp_jax.configs import first_difference
from rsmp_jax.errors import UserError
from rsmp_jax.files import check_writable, make_folder, write_json
from rsmp_jax.locks import hold

SETTINGS = "run.json"


def episode_list_path(config: dict, split: str) -> Path:
    return Path(config["episode_lists"]["folder"]) / f"{split}.json"


def parse_row(name: str, spec: str, agent: dict):
    """A row spec -> rsmp_jax.objectnav.agent.Row (model rows load their predictor)."""
    from rsmp_jax.mapping.config import MapConfig
    from rsmp_jax.objectnav.agent import Row
    from rsmp_jax.objectnav.predictors import load_predictor

    kind, _, where = spec.partition(":")
    if kind in ("partial", "oracle") and not where:
        return Row(name, kind)
    sources = {"shipped": [None], "run": [where], "ensemble": where.split(",")}.get(kind)
    if sources is None or (kind != "shipped" and not all(sources)) or (kind == "shipped" and where):
        raise UserError(f"row {name}={spec}: expected partial, oracle, shipped, run:DIR or ensemble:DIR,DIR,...")
    map_shape = MapConfig().map_shape + (27,)
    _, predict = load_predictor(sources, map_shape)
    weight = agent["uncertainty_weight"] if kind == "ensemble" else 0.0
    return Row(name, "model", predict, weight)


# What a record depends on: a folder refuses a config that differs here (rows may be added, and the
# number of episodes and the config's name may change).
RECORD_KEYS = ("split", "rules", "agent", "mapping", "episode_lists")


def shipped_run(rows: dict):
    """-> {"shipped": the installed shipped model's run name} when a row uses it, else {}."""
    if "shipped" not in rows.values():
        return {}
    from rsmp_jax.eval.shipped import installed_run
    return {"shipped": installed_run()}


def claim(out: Path, settings: dict) -> None:
    settings = {**settings, **shipped_run(settings["rows"])}
    path = out / SETTINGS
    if path.is_file():
        try:
            recorded = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise UserError(f"{path}: not readable JSON ({err}); restore it or choose another --out") from None
        there = {k: recorded.get(k) for k in RECORD_KEYS}
        there["rows"] = {k: v for k, v in recorded.get("rows", {}).items() if k in settings["rows"]}
        here = {**{k: settings[k] for k in RECORD_KEYS}, "rows": {k: settings["rows"][k] for k in there["rows"]}}
        if there != here:
            raise UserError(f"{out}: started with other settings ({first_difference(there, here, ('there', 'now'))}); "
                            "use the same, `rsmp objectnav resume`, or another --out")
        ran_shipped = [k for k, v in recorded.get("rows", {}).items() if v == "shipped"]
        if ran_shipped and "shipped" in settings and recorded.get("shipped") != settings["shipped"]:
            raise UserError(f"{out}: its rows {', '.join(ran_shipped)} ran with the shipped model of run "
                            f"{recorded.get('shipped')}, and the one installed now is {settings['shipped']}'s; "
                            "reinstall that one (`rsmp ship`), give the new model as a run directory "
                            "(--row NAME=run:DIR), or use another --out")
        settings = {**recorded, **settings, "rows": {**recorded["rows"], **settings["rows"]}}
    write_json(path, settings)


def record_path(out: Path, row: str, episode_id: str) -> Path:
    return out / "records" / row / f"{episode_id}.json"


def run_folder(config: dict, out, progress: bool = True) -> int:
    """Run every (episode, row) of `config` not yet in `out`; -> episodes run now."""
    from rsmp_jax.mapping.config import MapConfig
    from rsmp_jax.objectnav.agent import run_episode
    from rsmp_jax.objectnav.episodes import read_episodes
    from rsmp_jax.sim.generate import generate_scene
    from rsmp_jax.sim.render import Camera

    out = Path(out)
    if not config["rows"]:
        raise UserError(f"objectnav config {config['name']!r} has no rows: give them with --row NAME=SPEC "
                        "(e.g. --row ensemble=ensemble:DIR,DIR,...)")
    check_writable(out, "--out", folder=True)
    episodes, _ = read_episodes(episode_list_path(config, config["split"]))
    episodes = [e for e in episodes if e["split"] == config["split"]][:config["episodes"]]
    map_config = MapConfig(**config["mapping"])
    todo = [(e, name) for e in episodes for name in config["rows"] if not record_path(out, name, e["id"]).is_file()]
    rows = {name: parse_row(name, spec, config["agent"]) for name, spec in config["rows"].items()} if todo else {}
    make_folder(out)  # only once the episode list and every row's model have loaded
    with hold(out, "objectnav output folder"):
        claim(out, config)
        if not todo:
            return 0
        scenes = {}
        for episode, name in tqdm(todo, desc=f"objectnav {config['name']}", unit="episode", disable=not progress):
            if episode["scene_seed"] not in scenes:
                scenes = {episode["scene_seed"]: generate_scene(episode["scene_seed"])}
            record = run_episode(scenes[episode["scene_seed"]], episode, rows[name], config["agent"], config["rules"],
                                 map_config, Camera())
            write_json(record_path(out, name, episode["id"]), record)
    return len(todo)


def resume_folder(out, progress: bool = True) -> int:
    path = Path(out) / SETTINGS
    if not path.is_file():
        raise UserError(f"{out}: no {SETTINGS} (not an objectnav output folder); start it with `rsmp objectnav run`")
    try:
        config = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise UserError(f"{path}: not readable JSON ({err})") from None
    return run_folder(config, out, progress)


def read_records(out) -> tuple:
    """-> (config, {row: [records in the episode list's order]}) of an output folder."""
    out = Path(out)
    path = out / SETTINGS
    if not path.is_file():
        raise UserError(f"{out}: no {SETTINGS} (not an objectnav output folder)")
    config = json.loads(path.read_text())
    records = {}
    for row in config["rows"]:
        found = []
        for file in sorted((out / "records" / row).glob("*.json")):
            try:
                found.append(json.loads(file.read_text()))
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
                raise UserError(f"{file}: not readable JSON ({err}); delete it and resume to run it again") from None
        records[row] = found
    return config, records
