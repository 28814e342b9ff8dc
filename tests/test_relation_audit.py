"""The L_A audit's closed-form floors against brute force: every A_obj logit optimised numerically."""

import json

import jax.numpy as jnp
import numpy as np
import pytest
from jax.scipy.optimize import minimize

from rsmp_jax.eval.budget import gap_cell
from rsmp_jax.eval.relation_audit import audit_table, floors, type_label_counts
from rsmp_jax.graph.dense import relation_bce_dense
from rsmp_jax.graph.pooling import HARD_ROWS, pool_labels, pool_map
from rsmp_jax.train.rundir import final_mean

B, H, W, C = 3, 8, 8, 5


@pytest.fixture(scope="module")
def small_maps():
    """Partial maps over classes 0-3 of 5 (class 4 never observed, so the uniform rows' table is free)."""
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 4, (B, H, W))
    observed = rng.random((B, H, W)) < 0.4
    seen = np.where(rng.random((B, H, W)) < 0.8, labels, rng.integers(0, 4, (B, H, W)))   # 20 % mislabelled
    maps = np.full((B, H, W, C), 1.0 / C, np.float32)
    maps[observed] = (np.eye(C)[seen] * 0.7 + 0.3 / C)[observed]
    return maps, labels


def _brute_force(m, labels, shared: bool) -> float:
    """min over A_obj of the dense L_A: one (C, C) table per map, or one shared by all maps."""
    shape = (1, C, C) if shared else (B, C, C)
    loss = lambda a: relation_bce_dense(m, jnp.broadcast_to(a.reshape(shape), (B, C, C)), labels)
    return float(minimize(loss, jnp.zeros(int(np.prod(shape))), method="BFGS", options={"maxiter": 2000}).fun)


@pytest.mark.parametrize("pooling,out_hw", [("majority", (8, 8)), ("majority", (4, 4)), ("majority_uniform", (4, 4))])
def test_floors_match_brute_force(small_maps, pooling, out_hw):
    maps, labels = small_maps
    found = floors(type_label_counts(maps, labels, out_hw, pooling), HARD_ROWS[pooling])
    m = pool_map(jnp.asarray(maps), out_hw, pooling)
    pooled_labels = pool_labels(jnp.asarray(labels), out_hw, C)
    for key, shared in (("floor_per_map", False), ("floor_pooled", True)):
        reached = _brute_force(m, pooled_labels, shared)
        # the closed form is the infimum: the optimiser ends at or just above it (logits -> +-inf converge slowly)
        assert -1e-4 < reached - found[key] < 5e-3, (key, reached, found[key])
    assert found["floor_per_map"] <= found["floor_pooled"] + 1e-6
    assert found["maps_not_exact"] == 0


def test_dependent_pairs_and_observed_share(small_maps):
    maps, labels = small_maps
    counts = type_label_counts(maps, labels, (8, 8), "majority")
    observed = (pool_map(jnp.asarray(maps), (8, 8), "majority").sum(-1) > 0).reshape(B, -1).sum(1)
    found = floors(counts, "zero")
    assert found["observed_nodes"] == pytest.approx(observed.sum() / (B * H * W))
    assert found["dependent_pairs"] == pytest.approx(np.mean((observed / (H * W)) ** 2))
    assert floors(type_label_counts(maps, labels, (8, 8), "majority_uniform"), "uniform")["dependent_pairs"] == 1.0


def test_final_mean_and_audit_table(tmp_path):
    run = tmp_path / "records" / "cpu-m5-s0"
    run.mkdir(parents=True)
    (run / "config.json").write_text('{"data": {"root": "data/maps/x"}, "model": {"name": "m5"}}')
    lines = [f'{{"step": {s}, "relation_bce": {0.7 if s <= 200 else 0.6}}}' for s in range(10, 510, 10)]
    (run / "log.jsonl").write_text("\n".join(lines) + "\n")
    assert final_mean(run, "relation_bce") == pytest.approx(0.6)          # steps 210-500: the last 300
    assert final_mean(run, "ce") is None
    audit = {"data": "data/maps/x", "split": "train", "block": "full", "resolution": [64, 64], "pooling": "majority",
             "num_maps": 10, "observed_nodes": 0.2, "dependent_pairs": 0.04, "floor_per_map": 0.61,
             "floor_pooled": 0.62}
    belief = tmp_path / "records" / "cpu-m5_belief_hard-s0"   # L_A over every pair: not this floor's loss
    belief.mkdir()
    (belief / "config.json").write_text('{"data": {"root": "data/maps/x"}, "model": {"name": "m5", "m_p": "belief_hard"}}')
    (belief / "log.jsonl").write_text('{"step": 10, "relation_bce": 0.1}\n')
    text = audit_table([audit], tmp_path / "records")
    assert "| 0.6100 | 0.6200 | 0.6000 (1 run: cpu-m5 x1) |" in text


def test_budget_gap_cell_verdicts():
    assert gap_cell([0.22, 0.23, 0.24], [0.20, 0.21, 0.20]) == "+2.67 (2 SE 1.33): holds"
    assert gap_cell([0.20, 0.21], [0.22, 0.23]).endswith("reversed")
    assert gap_cell([0.20, 0.24], [0.22, 0.21]).endswith("not resolved")
    assert gap_cell([0.2], [0.1]) == "+10.00 (n < 2)" and gap_cell([], [0.1]) == "-"


def test_budget_table_from_records(tmp_path):
    from rsmp_jax.eval.budget import budget_table

    for variant, val, ce in (("m0", (0.20, 0.22), (0.9, 0.8)), ("m5", (0.18, 0.19), (1.0, 1.1))):
        for seed in (0, 1):
            run = tmp_path / f"cpu_2x-{variant}-s{seed}"
            run.mkdir()
            (run / "config.json").write_text(json.dumps({"protocol": "cpu_2x", "variant": variant, "train": {"seed": seed}}))
            (run / "metrics-test.json").write_text(json.dumps({"step": 700, "all": {"mIoU": val[seed] + 0.02}}))
            (run / "curve-val.jsonl").write_text(json.dumps({"step": 700, "all_mIoU": val[seed]}) + "\n")
            # the last 300 steps (410-700) log ce[seed], the steps before them 5.0
            (run / "log.jsonl").write_text("".join(json.dumps({"step": s, "ce": ce[seed] if s > 400 else 5.0}) + "\n"
                                                   for s in range(10, 710, 10)))
    text, figure = budget_table(tmp_path, tmp_path)
    row = next(line for line in text.splitlines() if line.startswith("| 2x |"))
    assert row == ("| 2x | cpu_2x | 700 | 21.00 ± 1.41 (2) | 18.50 ± 0.71 (2) | -2.50 (2 SE 2.24): reversed | "
                   "23.00 ± 1.41 (2) | 20.50 ± 0.71 (2) | -2.50 (2 SE 2.24): reversed | 0.850 ± 0.071 (2) | "
                   "1.050 ± 0.071 (2) |")
    assert "| 1x | cpu | - | not run |" in text and figure.is_file()


def test_probe_counts_match_loops():
    from rsmp_jax.eval.relation_probe import map_counts

    rng = np.random.default_rng(1)
    maps, labels, observed = rng.random((2, 4, 5, C)), rng.integers(0, C, (2, 4, 5)), rng.random((2, 4, 5)) < 0.5
    seen, hidden = map_counts(maps, labels, observed)
    for b in range(2):
        for k in range(C):
            assert seen[b, k] == sum(observed[b, i, j] and maps[b, i, j].argmax() == k for i in range(4) for j in range(5))
            assert hidden[b, k] == sum(not observed[b, i, j] and labels[b, i, j] == k for i in range(4) for j in range(5))


def test_probe_cross_entropy_by_hand():
    from rsmp_jax.eval.relation_probe import cross_entropy

    h = np.array([[3, 1, 0], [0, 2, 2]])
    q = np.array([0.5, 0.25, 0.25])
    assert cross_entropy(q, h) == pytest.approx(-(3 * np.log(0.5) + np.log(0.25) + 4 * np.log(0.25)) / 8)
    assert cross_entropy(h / h.sum(1, keepdims=True), h) == pytest.approx(
        -(3 * np.log(0.75) + np.log(0.25) + 4 * np.log(0.5)) / 8)   # the ceiling: each map's own entropy
    assert cross_entropy(np.array([[1.0, 0.0, 0.0]]), np.array([[2, 0, 0]])) == 0.0   # 0 log 0 = 0, no -0.0


def _rule_counts(rng, maps: int, decided: bool):
    """Per map one key class among 3 observed (with noise in classes 3-5); every hidden cell holds class
    3 + key (decided) or one class drawn apart from the key (not decided)."""
    key = rng.integers(0, 3, maps)
    seen = rng.integers(0, 4, (maps, 6)) * (rng.random((maps, 6)) < 0.5)   # noise in classes 3-5, never a key
    seen[:, 3:] += 2
    seen[np.arange(maps), key] += rng.integers(5, 20, maps)
    answer = 3 + (key if decided else rng.integers(0, 3, maps))
    hidden = np.zeros((maps, 6), int)
    hidden[np.arange(maps), answer] = rng.integers(10, 40, maps)
    return seen, hidden


@pytest.mark.parametrize("decided", [True, False])
def test_the_probe_finds_a_rule_and_nothing_where_there_is_none(decided):
    import jax

    from rsmp_jax.eval.relation_probe import probe_counts

    rng = np.random.default_rng(2)
    splits = [_rule_counts(rng, n, decided) for n in (400, 200, 200)]
    r = probe_counts(*splits, jax.random.PRNGKey(0), weight_decays=(0.0,))
    assert r["ceiling"] <= r["probe"] + 1e-6 and r["possible"] > 0.5
    if decided:
        assert r["share"] > 0.95            # the key decides the hidden class: the probe recovers it
    else:
        assert abs(r["share"]) < 0.05       # nothing to find: the probe does no better than the prior
