import json
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

from rsmp_jax.errors import UserError
from rsmp_jax.eval.evaluator import Evaluator
from rsmp_jax.classes import DOOR, FREE_SPACE, STRUCTURE, VOID
from rsmp_jax.eval.metrics import (calibration_bins, confusion_matrix, expected_calibration_error,
                                   objects_through_walls, scores)
from rsmp_jax.eval.report import per_class_table
from rsmp_jax.eval.tables import results_dir, write_tables
from test_train import make_split


def test_confusion_and_scores_equal_the_hand_computed_ones():
    labels = jnp.array([0, 0, 1, 1, 2, 2, 3])
    pred = jnp.array([0, 1, 1, 1, 0, 2, 0])
    mask = jnp.array([1, 1, 1, 1, 1, 1, 0], bool)  # the class-3 cell does not count
    counts = np.asarray(confusion_matrix(pred, labels, mask, 4))
    np.testing.assert_array_equal(counts, [[1, 1, 0, 0], [0, 2, 0, 0], [1, 0, 1, 0], [0, 0, 0, 0]])  # rows = truth
    s = scores(counts)
    assert s["present"] == [True, True, True, False] and s["cells"] == 6
    np.testing.assert_allclose(s["iou"][:3], [1 / 3, 2 / 3, 1 / 2])  # TP / (TP + FP + FN)
    np.testing.assert_allclose(s["f1"][:3], [2 / 4, 4 / 5, 2 / 3])  # 2TP / (2TP + FP + FN)
    np.testing.assert_allclose(s["acc"][:3], [1 / 2, 1, 1 / 2])  # TP / (TP + FN)
    assert s["iou"][3] is None and s["f1"][3] is None and s["acc"][3] is None
    np.testing.assert_allclose([s["mIoU"], s["mF1"], s["mAcc"], s["pixel_acc"]],
                               [(1 / 3 + 2 / 3 + 1 / 2) / 3, (1 / 2 + 4 / 5 + 2 / 3) / 3, 2 / 3, 4 / 6])


def slow_ece(logits, labels, bins=15):
    """Expected calibration error written out: softmax per cell, then one pass per bin."""
    logits = np.asarray(logits, np.float64)
    probs = np.exp(logits - logits.max(-1, keepdims=True))
    probs /= probs.sum(-1, keepdims=True)
    confidence, correct = probs.max(-1), probs.argmax(-1) == labels
    ece = 0.0
    for k in range(bins):
        in_bin = (confidence > k / bins) & (confidence <= (k + 1) / bins)
        if in_bin.any():
            ece += in_bin.sum() / len(labels) * abs(correct[in_bin].mean() - confidence[in_bin].mean())
    return ece


def slow_objects_through_walls(pred, labels):
    """Cell by cell: predicted as an object (not void, structure, free space or door), truth a wall or outside."""
    objects = [p not in (VOID, STRUCTURE, FREE_SPACE, DOOR) for p in pred]
    on_walls = [o and t in (STRUCTURE, VOID) for o, t in zip(objects, labels)]
    return sum(on_walls) / sum(objects) if any(objects) else None


def test_calibration_and_walls_equal_slow_references():
    rng = np.random.default_rng(3)
    logits = (3.0 * rng.normal(size=(500, 27))).astype(np.float32)
    labels = np.where(rng.uniform(size=500) < 0.5, logits.argmax(-1), rng.integers(0, 27, 500))
    mask = rng.uniform(size=500) < 0.8
    bins = calibration_bins(jnp.asarray(logits), jnp.asarray(labels), jnp.asarray(mask))
    assert bins.shape == (3, 15) and float(bins[0].sum()) == mask.sum()
    np.testing.assert_allclose(expected_calibration_error(bins), slow_ece(logits[mask], labels[mask]), atol=1e-6)
    pred = logits.argmax(-1)
    counts = np.asarray(confusion_matrix(jnp.asarray(pred), jnp.asarray(labels), jnp.asarray(mask), 27))
    np.testing.assert_allclose(objects_through_walls(counts), slow_objects_through_walls(pred[mask], labels[mask]))
    assert objects_through_walls(np.diag(np.eye(27)[VOID])) is None  # nothing predicted as an object
    # perfectly calibrated: every cell 60 % sure and right 60 % of the time -> 0
    sure = np.log(np.full((10, 27), 0.4 / 26))
    sure[:, 0] = np.log(0.6)
    flat = calibration_bins(jnp.asarray(sure), jnp.asarray([0] * 6 + [1] * 4), jnp.ones(10, bool))
    assert abs(expected_calibration_error(flat)) < 1e-6


def test_evaluator_equals_a_numpy_loop_on_all_and_unobserved_cells():
    split = make_split(7, seed=1)  # 7 maps, batches of 3: the last one is padded
    table = np.random.default_rng(2).normal(size=(27, 27)).astype(np.float32)
    model = SimpleNamespace(apply=lambda params, state, maps, train: (maps @ params["w"], state, {}))
    result = Evaluator(split, model, batch_size=3).run({"w": jnp.asarray(table)}, {})
    logits = split.maps @ table
    pred = logits.argmax(-1)
    for name, mask in (("all", np.ones_like(split.observed)), ("unobserved", ~split.observed)):
        expected = np.zeros((27, 27), np.int64)
        np.add.at(expected, (split.labels[mask], pred[mask]), 1)
        got = dict(result[name])
        ece, walls = got.pop("ece"), got.pop("objects_through_walls")
        assert got == scores(expected), name
        np.testing.assert_allclose(ece, slow_ece(logits[mask], split.labels[mask]), atol=1e-5)
        np.testing.assert_allclose(walls, slow_objects_through_walls(pred[mask], split.labels[mask]))
    assert result["maps"] == 7 and result["all"]["cells"] == 7 * 8 * 8


def fake_run(root, name, protocol, variant, miou, seed=None, **beyond_paper):
    run = root / name
    run.mkdir()
    config = {"name": f"{protocol}.py:{variant}", "protocol": protocol, "variant": variant}
    if seed is not None:
        config["train"] = {"seed": seed}
    (run / "config.json").write_text(json.dumps(config))
    confusion = np.diag(np.arange(27) + 1)
    confusion[0, 1] = 1
    result = {"config": variant, "split": "test", "step": 12, "maps": 3, "all": scores(confusion),
              "unobserved": scores(confusion)}
    result["all"].update(mIoU=miou, **beyond_paper)
    (run / "metrics-test.json").write_text(json.dumps(result))
    return result


def test_tables_come_from_run_directories(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    result = fake_run(runs, "cpu-m0", "cpu", "m0", 0.1234, objects_through_walls=0.05, ece=0.031)
    fake_run(runs, "cpu-m1", "cpu", "m1", 0.2)  # evaluated before the columns beyond the paper existed
    fake_run(runs, "paper-m0", "paper", "m0", 0.9)  # another protocol: not in the cpu tables
    tables = {"t": {"title": "T", "figures": ("iou",), "rows": [("M0", "m0", "base", (24.87, 0.3845, 33.18)),
                                                                ("M1", "m1", "more", (25.79, 0.3959, 33.83)),
                                                                ("M2", "m2", "", (25.97, 0.3987, 34.20))]}}
    path, figure = write_tables(tables, runs, "cpu", tmp_path / "out")
    assert figure.name == "t-iou.png" and figure.read_bytes()[:4] == b"\x89PNG"
    text = path.read_text()
    m0 = next(line for line in text.splitlines() if line.startswith("| M0 "))
    assert "| 12.34 |" in m0 and f"{result['all']['mF1']:.4f}" in m0 and "24.87" in m0 and "90.00" not in text
    assert "../runs/cpu-m0" in m0 and "| 5.00 | 3.10 |" in m0  # objects through walls, ECE
    assert "| - | - |" in next(line for line in text.splitlines() if line.startswith("| M1 "))
    assert "not run" in next(line for line in text.splitlines() if line.startswith("| M2 "))
    assert "| cells |" in per_class_table(result, "x") and "| 26 | clothes |" in per_class_table(result, "x")
    fake_run(runs, "cpu-m0-again", "cpu", "m0", 0.2)
    with pytest.raises(UserError, match="two runs of cpu.py:m0"):
        write_tables(tables, runs, "cpu", tmp_path / "out")
    # the cpu protocol's tables are the main results; another protocol's never overwrite them
    assert (results_dir("cpu"), results_dir("cpu_wide")) == ("experiments/results", "experiments/results/cpu_wide")


def test_tables_average_seeds_and_judge_the_orderings(tmp_path):
    from rsmp_jax.eval.tables import collect_runs, verdict

    runs = tmp_path / "runs"
    runs.mkdir()
    for seed, (m0, m5, m1) in enumerate([(0.10, 0.20, 0.11), (0.12, 0.21, 0.09), (0.11, 0.22, 0.10)]):
        fake_run(runs, f"cpu-m0-s{seed}", "cpu", "m0", m0, seed)
        fake_run(runs, f"cpu-m5-s{seed}", "cpu", "m5", m5, seed)
        fake_run(runs, f"cpu-m1-s{seed}", "cpu", "m1", m1, seed)
    fake_run(runs, "cpu-np", "cpu", "no_prediction", 0.05)
    fake_run(runs, "cpu-m2-s0", "cpu", "m2", 0.3, 0)
    tables = {"t": {"title": "T", "figures": ("iou",), "rows": [("M0", "m0", "", (1, 0.1, 1)), ("M5", "m5", "", (2, 0.2, 2))],
                    "orderings": [("M5 > M0", [("m5", "m0")]), ("M0 > M5", [("m0", "m5")]),
                                  ("M1 > M0", [("m1", "m0")]), ("M3 > M0", [("m3", "m0")]),
                                  ("M2 > M0", [("m2", "m0")]), ("M0 > NP", [("m0", "no_prediction")])],
                    "deterministic": ("no_prediction",)}}
    path, figure = write_tables(tables, runs, "cpu", tmp_path / "out")
    assert figure.read_bytes()[:4] == b"\x89PNG"  # per-class bars with error bars over the 3 seeds
    text = path.read_text()
    m0 = next(line for line in text.splitlines() if line.startswith("| M0 "))
    assert "| 3 | 11.00 ± 1.00 |" in m0 and m0.count("[cpu-m0-s") == 3
    found = collect_runs(runs, "cpu")
    assert [seed for _, _, seed in found["m0"]] == [0, 1, 2]
    assert "- M5 > M0: holds" in text
    assert "- M0 > M5: reversed: m0 - m5 = -10.00" in text
    assert "- M1 > M0: not resolved: m1 - m0 = -1.00" in text
    assert "- M3 > M0: not run (m3 missing)" in text
    assert "- M2 > M0: not resolved: m2 - m0 = +19.00 with n = 1, 3" in text  # one seed is not enough
    assert verdict(found, [("m0", "no_prediction")], ("no_prediction",)) == "holds"
    assert verdict(found, [("m0", "no_prediction")]).startswith("not resolved")
    mixed = verdict(found, [("m5", "m0"), ("m1", "m0"), ("m0", "m5")])  # every pair is named, worst group first
    assert mixed == ("reversed: m0 - m5 = -10.00 (2 SE = 1.63) (not resolved: m1 - m0 = -1.00 (2 SE = 1.63); "
                     "holds: m5 - m0 = +10.00 (2 SE = 1.63))")


def test_class_gaps_list_the_largest_per_class_differences_and_add_up_to_the_miou_gap(tmp_path):
    from rsmp_jax.eval.tables import class_gaps, collect_runs

    runs = tmp_path / "runs"
    runs.mkdir()
    base = fake_run(runs, "cpu-m0-s0", "cpu", "m0", 0.0, 0)["all"]["iou"]
    for seed, (void, table) in enumerate([(-0.30, 0.02), (-0.24, 0.034)]):  # means -0.27 and +0.027
        result = fake_run(runs, f"cpu-m5-s{seed}", "cpu", "m5", 0.0, seed)
        result["all"]["iou"] = [v + (void if c == 0 else table if c == 3 else 0.0) for c, v in enumerate(base)]
        (runs / f"cpu-m5-s{seed}" / "metrics-test.json").write_text(json.dumps(result))
    text = class_gaps(collect_runs(runs, "cpu"), "m5", "m0")
    assert ("lower on 1 of the 27 classes; largest losses void -27.00; largest gains table +2.70; "
            "their mean, -0.90, is the mIoU gap") in text
    assert class_gaps(collect_runs(runs, "cpu"), "m5", "m4").endswith("not run (m4 missing)")
    tables = {"t": {"title": "T", "rows": [("M0", "m0", "", None)], "class_gaps": [("m5", "m0")]}}
    path, = write_tables(tables, runs, "cpu", tmp_path / "out")
    assert f"- {text}" in path.read_text()


def test_summary_puts_protocols_side_by_side_and_refreshes_the_readme_block(tmp_path):
    from rsmp_jax.eval.summary import README_BEGIN, README_END, read_block, replace_block, summary_markdown

    runs = tmp_path / "runs"
    runs.mkdir()
    for seed, miou in enumerate((0.10, 0.12)):
        fake_run(runs, f"cpu-m0-s{seed}", "cpu", "m0", miou, seed)
    fake_run(runs, "cpu-np", "cpu", "no_prediction", 0.05)
    fake_run(runs, "wide-m0", "cpu_wide", "m0", 0.2, 0)
    times = (0, 60, 120, 1000, 1060)  # a stop of 880 s (a session's end) between the third and fourth record
    (runs / "cpu-m0-s0" / "log.jsonl").write_text("".join(json.dumps({"step": 10 * i, "time": t}) + "\n"
                                                         for i, t in enumerate(times)))
    tables = {"a": {"title": "A", "rows": [("M0", "m0", "", (24.87, 0.38, 33.1)), ("M5", "m5", "", None)],
                    "orderings": [("M0 > NP", [("m0", "no_prediction")])], "deterministic": ("no_prediction",)},
              "b": {"title": "B", "summary_label": "lam {}", "rows": [("0.1", "m5_l", "", (25.0, 0.4, 30.0)),
                                                                      ("again", "m0", "", (1, 1, 1))]},
              "c": {"title": "C", "rows": [("NP", "no_prediction", "", (16.69, 0.27, 21.48))]}}
    text = summary_markdown(tables, runs, ("cpu", "cpu_wide"), tmp_path)
    head, timed = text.split("Training time a run")
    rows = {line.split(" | ")[0][2:]: line for line in head.splitlines() if line.startswith("| ")}
    assert rows["M0"] == "| M0 | 24.87 | 11.00 ± 1.41 (2) | 20.00 (1) |"
    assert rows["M5"] == "| M5 | - | not run | not run |"
    assert rows["lam 0.1"] == "| lam 0.1 | 25.00 | not run | not run |" and "again" not in rows  # m0 once, first label
    assert rows["NP"] == "| NP | 16.69 | 5.00 (1) | not run |"
    assert rows["M0 > NP"] == "| M0 > NP | holds | not run (no_prediction missing) |"
    assert "cpu 2.20x, cpu_wide not run (the paper: 1.49x;" in text
    assert "| M0 | 3 | - |" in timed and "| NP |" not in timed  # 3 minutes of training; no logs, no row
    readme = f"intro\n{README_BEGIN}\nstale numbers\n{README_END}\nafter\n"
    fresh = replace_block(readme, text)
    assert read_block(fresh) == text and fresh.startswith("intro\n") and fresh.endswith(f"{README_END}\nafter\n")
    assert replace_block(fresh, text) == fresh
    with pytest.raises(UserError, match="no block to replace"):
        replace_block("a README without the markers", text)


def test_panels_show_several_methods_side_by_side(tmp_path):
    from rsmp_jax.eval.figures import save_panels

    rng = np.random.default_rng(0)
    maps = rng.dirichlet(np.ones(27), size=(2, 8, 8)).astype(np.float32)
    labels = rng.integers(0, 27, size=(2, 8, 8))
    save_panels(tmp_path / "p.png", maps, {"A": labels, "B": labels[::-1]}, labels=labels, row_titles=["x", "y"])
    import matplotlib.image

    width = matplotlib.image.imread(tmp_path / "p.png").shape[1]
    save_panels(tmp_path / "one.png", maps, labels, labels=labels)
    assert width > matplotlib.image.imread(tmp_path / "one.png").shape[1]  # one more column


def test_moving_mean_equals_a_loop_over_windows():
    from rsmp_jax.eval.figures import moving_mean

    steps, values = np.arange(10, 110, 10), np.random.default_rng(0).random(10)
    for window in (1, 2, 3, 9, 10, 25):
        w = min(window, len(values))
        got_steps, got = moving_mean(steps, values, window)
        want = [values[i:i + w].mean() for i in range(len(values) - w + 1)]
        np.testing.assert_allclose(got, want, rtol=1e-12)
        assert list(got_steps) == [steps[i + w // 2] for i in range(len(values) - w + 1)]


def test_per_class_error_bars_stop_at_zero(tmp_path, monkeypatch):
    import matplotlib.axes

    from rsmp_jax.eval.figures import save_per_class_bars

    drawn = []
    bar = matplotlib.axes.Axes.bar
    monkeypatch.setattr(matplotlib.axes.Axes, "bar", lambda self, *a, **k: drawn.append(k["yerr"]) or bar(self, *a, **k))
    values, spread = [0.01] + [0.5] * 26, [0.05] + [0.1] * 26
    save_per_class_bars(tmp_path / "b.png", {"M0": values}, "IoU", "t", errors={"M0": spread})
    (lower, upper), = drawn
    np.testing.assert_allclose(lower, [1.0] + [10.0] * 26)  # the first bar's 1 % - 5 % would go below 0
    np.testing.assert_allclose(upper, [5.0] + [10.0] * 26)


def test_tables_choose_on_the_last_val_curve_point_not_on_test(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    for seed, (val_a, val_b) in enumerate([(0.30, 0.20), (0.32, 0.26)]):
        for variant, val, test in (("a", val_a, 0.1), ("b", val_b, 0.9)):  # b is better on test only
            fake_run(runs, f"cpu-{variant}-s{seed}", "cpu", variant, test, seed)
            points = [{"step": 5, "all_mIoU": 0.0, "unobserved_mIoU": 0.0},
                      {"step": 12, "all_mIoU": val, "unobserved_mIoU": val / 2}]
            (runs / f"cpu-{variant}-s{seed}" / "curve-val.jsonl").write_text(
                "".join(json.dumps(p) + "\n" for p in points[::-1]))  # read in step order
    tables = {"t": {"title": "T", "rows": [("A", "a", "", None), ("B", "b", "", None), ("C", "c", "", None)],
                    "choose_on_val": ("a", "b", "c")}}
    text = write_tables(tables, runs, "cpu", tmp_path / "out")[0].read_text()
    assert "| A | 2 | 31.00 ± 1.41 | 15.50 ± 0.71 |" in text and "| C | 0 | - | - |" in text
    assert "- best on val among a, b, c: A (31.00) (c not run)" in text
