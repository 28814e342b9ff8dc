"""Map-prediction experiments of the RSMPNet paper (Tables 1-3), shared by paper.py, cpu.py, smoke.py.

A config = PROTOCOLS[protocol] (dataset, widths, optimisation) + VARIANTS[variant] (which model).
Variants: the paper's rows m0..m5, `m5_lambda<l>` for the lambda sweep (Table 2), `m5_<pooling>`
(M5 with M_p pooled as `majority_uniform` or `soft_max`, docs/models.md; in no table yet),
`m5_released` (M5 with the released code's relationship-layer body, a row of Table 1), `m5_belief_hard`,
`m5_belief_soft`, `m5_belief_soft_stop` (M_p from the network's class belief, beyond the paper) and
their control `m0_heads`, `m5_affinity` (SeGRM over a feature affinity, Context Prior's form) and its
control `m0_affinity` (issue 31, docs/models.md), `sscnav`,
`sscnav_zero_init` (SSCNav with every residual block's last BN starting at scale 0, our deviation),
`sscnav_recipe` (SSCNav with its released code's input encoding, optimiser and batch size:
VARIANT_OPTIMISERS), `sscnav_recipe_zero_init` (the same, zero-initialised residual BNs),
`sscnav_recipe_zero_init_void` (the same with void counted in its loss, our deviation) and
`no_prediction` (Table 3). TABLES says which variant fills which row and holds the paper's own
numbers, which `rsmp tables` prints beside ours (ours always come from run directories).

Protocols:
- paper: the paper's section 4.2: Adam lr 2e-4, batch 8, 50 epochs, full ResNet-18 widths (a GPU);
         with the released code's optimiser settings (jws39/semantic-map-prediction train_options.py):
         Adam beta1 0.5 and the rate x0.99 after every epoch, and the authors' M_p ("soft_max"
         pooling, for the variants with SeGRM; docs/models.md says why and what it costs).
- cpu:   the ablation on a 2-core CPU, run in parts: the "cpu" dataset of experiments/datasets.py
         (400 / 60 / 100 houses), channel widths x 0.25, 6 epochs (3,600 steps), lr 2e-3.
- cpu_wide: the cpu protocol at widths x 0.5 (the width at which M0 clears 1.4x No Prediction on val).
- cpu_2x, cpu_4x: the cpu protocol at 2x and 4x its steps (12 and 24 epochs), for the budget table of
         issue 31 (does the budget change the sign of M5 - M0? rsmp_jax/eval/budget.py).
- control: the relational control benchmark (issue 31, docs/control.md): the "control" dataset of
         experiments/datasets.py (maps whose hidden object's class a far observed key decides), widths
         x 0.25, 7 epochs (1,400 steps); the val split scored 20 times along a run ("curve_points") for
         the steps-to-threshold of the rule-cell accuracy. Sized on val (experiments/results/control/
         README.md): with a 6 x 6 hidden object M0 had not learned even where it lies after 1,000 steps.
- control_5x: the control protocol at 5x its steps (7,000), val scored 35 times along a run.
- smoke: seconds, for tests and for trying the commands.
- demo:  `make demo`: the smoke dataset, 240 steps of a narrow model (about two minutes).
"""

LAMBDAS = (0.1, 0.3, 0.5, 0.7, 0.9)
# issue 31: the class heads' cross-entropy weights tried on cpu val beside the design value 1 (belief M_p)
HEAD_WEIGHTS = (0.1,)
# issue 31: learning rates tried on cpu val for M0 and M5 beside the protocol's (2e-3 was chosen for M0 alone)
RATES = (1e-3,)

PROTOCOLS = {
    "paper": {"width": 1.0, "data": "data/maps/paper", "epochs": 50, "batch_size": 8, "learning_rate": 2e-4,
              "beta1": 0.5, "lr_decay_per_epoch": 0.99, "pooling": "soft_max",
              "checkpoint_every": 1000, "log_every": 50},
    # A 10x larger step than the paper's for a ~70x shorter run (the paper's batch kept); lr 2e-3 was
    # chosen on val on the first cpu dataset (m0 val mIoU 4.04 with 2e-4 for 3 epochs; 4.39 with 1e-3
    # and 5.29 with 3e-3 for 1 epoch; 2e-3 stays clear of the instability of the largest). Epochs
    # chosen on val on the current dataset (experiments/cpu_budget.py, records in
    # experiments/results/runs/cpu_budget-*): m0 val mIoU all / unobserved 19.16 / 7.56 after 3
    # epochs, 19.80 / 7.83 after 6, 20.03 / 7.36 after 10, No Prediction 14.37 / 1.00; 6 is the knee
    # (3,600 steps). A per-epoch rate decay did not help on val (m0, 6 epochs: x0.7 per epoch 19.63 /
    # 7.60, x0.5 18.39 / 7.22, against 19.80 / 7.83 constant; records cpu_budget-m0-e6-d0.*), so the
    # rate stays constant.
    "cpu": {"width": 0.25, "data": "data/maps/cpu", "epochs": 6, "batch_size": 8, "learning_rate": 2e-3,
            "checkpoint_every": 100, "log_every": 10},
    # The cpu protocol at channel width 0.5 (issue 11's 1.4x target): on val, m0 after 6 epochs
    # 21.70 / 8.91 mIoU all / unobserved (1.51x No Prediction's 14.37) against 19.80 / 7.83 at width
    # 0.25 (record cpu_budget-m0-e6-w0.5); neither more epochs (10: 20.03) nor six times the houses
    # (cpu_budget-m0-e1-pcpu_houses: 19.69) got width 0.25 to 1.4x. About 3x a cpu run's cost.
    "cpu_wide": {"width": 0.5, "data": "data/maps/cpu", "epochs": 6, "batch_size": 8, "learning_rate": 2e-3,
                 "checkpoint_every": 100, "log_every": 10},
    # issue 31 item 4: the cpu protocol at 2x and 4x its steps (M0 and M5, rsmp_jax/eval/budget.py)
    **{f"cpu_{k}x": {"width": 0.25, "data": "data/maps/cpu", "epochs": 6 * k, "batch_size": 8, "learning_rate": 2e-3,
                    "checkpoint_every": 100, "log_every": 10} for k in (2, 4)},
    "control": {"width": 0.25, "data": "data/maps/control", "epochs": 7, "batch_size": 8, "learning_rate": 2e-3,
                "checkpoint_every": 50, "log_every": 10, "curve_points": 20},
    # issue 31: the control protocol at 5x its steps (35 epochs = 7,000), to find the budget at which M0
    # learns the rule and whether a relation row learns it sooner (steps-to-threshold every 200 steps)
    "control_5x": {"width": 0.25, "data": "data/maps/control", "epochs": 35, "batch_size": 8, "learning_rate": 2e-3,
                   "checkpoint_every": 100, "log_every": 10, "curve_points": 35},
    "smoke": {"width": 0.125, "data": "data/maps/smoke", "epochs": 1, "batch_size": 4, "learning_rate": 2e-4,
              "checkpoint_every": 20, "log_every": 5},
    # `make demo`: the smoke dataset (built in data/demo/maps), trained long enough (240 steps, ~2 minutes) to learn something.
    "demo": {"width": 0.125, "data": "data/demo/maps", "epochs": 40, "batch_size": 4, "learning_rate": 2e-3,
             "checkpoint_every": 60, "log_every": 10},
}

# optional train keys (rsmp_jax.train.config.OPTIONAL): a protocol that leaves them out keeps Adam's
# b1 = 0.9 and a constant rate, and its configs stay as they were
OPTIONAL_TRAIN_KEYS = ("beta1", "lr_decay_per_epoch")

# a protocol's "pooling" (rsmp_jax.graph.pooling) goes to the variants with SeGRM that name none;
# without it they keep the model default ("majority")
SEGRM_MODELS = ("m1", "m3", "m4", "m5")

# variant -> model config without the protocol's width (the model registry checks the keys)
VARIANTS = {
    "no_prediction": {"name": "no_prediction"},
    "sscnav": {"name": "sscnav"},
    "m0": {"name": "l2m_unet"},
    "m1": {"name": "m1"},
    "m2": {"name": "m2"},
    "m3": {"name": "m3", "lambda": 0.3},
    "m4": {"name": "m4", "lambda": 0.3},
    "m5": {"name": "m5", "lambda": 0.3},
    **{f"m5_lambda{lam}": {"name": "m5", "lambda": lam} for lam in LAMBDAS if lam != 0.3},
    **{f"m5_{mode}": {"name": "m5", "lambda": 0.3, "pooling": mode} for mode in ("majority_uniform", "soft_max")},
    # M5 with the relationship layers' body of the authors' released code (their AE module: 1x1
    # conv-BN-ReLU before and after the modules; docs/models.md, differences row 4)
    "m5_released": {"name": "m5", "lambda": 0.3, "body": "released"},
    # beyond the paper (issue 31): M5 whose layers' module outputs are gated per channel from 0, so it starts
    # as M0 (rsmp_jax.graph.reasoning, body "gated"); its control is M0 itself (the gates add 2 D per layer)
    "m5_gated": {"name": "m5", "lambda": 0.3, "body": "gated"},
    # our deviation (docs/models.md): every residual block's last BN starts at scale 0 (Goyal et al.)
    "sscnav_zero_init": {"name": "sscnav", "residual_bn_init": "zero"},
    # beyond the paper (issue 31, docs/models.md): M_p from the network's own class belief where a node is
    # unobserved (rsmp_jax.graph.belief), each block's class head trained by its cross-entropy; and the
    # control, M0 with the same heads and loss but no propagation
    **{f"m5_{m_p}": {"name": "m5", "lambda": 0.3, "pooling": "majority", "m_p": m_p}
       for m_p in ("belief_hard", "belief_soft", "belief_soft_stop")},
    "m0_heads": {"name": "m0_heads"},
    # beyond the paper (issue 31): SeGRM over a feature affinity in Context Prior's form, its affinity loss as
    # L_A; and its control, M0 with the same codes and loss at the last block but no propagation
    "m5_affinity": {"name": "m5", "lambda": 0.3, "relation": "affinity"},
    "m0_affinity": {"name": "m0_affinity", "lambda": 0.3},
    # SSCNav trained as its released code trains it (docs/models.md, differences row 13): its input
    # encoding here, its optimiser in VARIANT_OPTIMISERS
    "sscnav_recipe": {"name": "sscnav", "input_encoding": "one_hot_unknown"},
    # the same with our zero-initialised residual BNs (the remedy docs/models.md measures)
    "sscnav_recipe_zero_init": {"name": "sscnav", "input_encoding": "one_hot_unknown", "residual_bn_init": "zero"},
    # and with void counted in its loss (our deviation, issue 32): SSCNav's metric never scores its
    # "unknown" (our void), the paper's does (experiments/results/sscnav/README.md)
    "sscnav_recipe_zero_init_void": {"name": "sscnav", "input_encoding": "one_hot_unknown", "residual_bn_init": "zero",
                                     "loss_void": "counted"},
}

# settings chosen on cpu val (issue 31): the class heads' cross-entropy weight of belief M_p (1 by design),
# and M0's and M5's learning rate (VARIANT_RATES below)
VARIANTS.update({f"m5_belief_hard_head{w}": {**VARIANTS["m5_belief_hard"], "head_weight": w} for w in HEAD_WEIGHTS})
VARIANTS.update({f"{base}_lr{rate:g}": dict(VARIANTS[base]) for base in ("m0", "m5") for rate in RATES})

# SSCNav's optimiser (real-stanford/SSCNav train_cmplt.py and configs/config.json): Adam lr 1e-3 with
# PyTorch's weight decay 1e-6, the rate decayed as (1 - step / total) ** 0.9 over the run, batch 4.
# It replaces the protocol's batch size, rate and optional keys; the protocol's epochs are kept, so
# the run sees as many training maps as every other row (docs/models.md says why not the same wall time).
SSCNAV_OPTIMISER = {"batch_size": 4, "learning_rate": 1e-3, "weight_decay": 1e-6, "poly_power": 0.9}

# variant -> its own optimiser settings (the others take the protocol's)
VARIANT_OPTIMISERS = {variant: SSCNAV_OPTIMISER
                      for variant in ("sscnav_recipe", "sscnav_recipe_zero_init", "sscnav_recipe_zero_init_void")}
# variant -> its own learning rate in place of the protocol's, the rest of the protocol's optimiser kept
VARIANT_RATES = {f"{base}_lr{rate:g}": rate for base in ("m0", "m5") for rate in RATES}


def make_config(protocol: str, variant: str) -> dict:
    if protocol not in PROTOCOLS:
        raise KeyError(f"unknown protocol {protocol!r} (known: {', '.join(PROTOCOLS)})")
    if variant not in VARIANTS:
        raise KeyError(f"unknown variant {variant!r} (known: {', '.join(VARIANTS)})")
    p = PROTOCOLS[protocol]
    optimiser = VARIANT_OPTIMISERS.get(variant) or {k: p[k] for k in ("batch_size", "learning_rate", *OPTIONAL_TRAIN_KEYS)
                                                    if k in p}
    if variant in VARIANT_RATES:
        optimiser = {**optimiser, "learning_rate": VARIANT_RATES[variant]}
    model = {**VARIANTS[variant], "num_classes": 27}
    if model["name"] != "no_prediction":
        model["width"] = p["width"]
    if model["name"] in SEGRM_MODELS and "pooling" in p:
        model.setdefault("pooling", p["pooling"])
    return {
        "name": f"{protocol}.py:{variant}", "protocol": protocol, "variant": variant,
        "model": model,
        "data": {"root": p["data"], "map_shape": [64, 64, 27], "train_split": "train", "eval_split": "test"},
        "train": {"epochs": p["epochs"], "seed": 0, "checkpoint_every": p["checkpoint_every"], "log_every": p["log_every"],
                  "eval_batch_size": 32, **optimiser},
    }


# The paper's numbers (mIoU %, mF1, mAcc %), from ../shared/seeds/rsmpnet-paper.txt Tables 1-3.
TABLES = {
    "ablation": {
        "title": "Ablation (paper Table 1)",
        "rows": [
            ("M0", "m0", "UNet-ResNet18 (L2M)", (24.87, 0.3845, 33.18)),
            ("M1", "m1", "+ SeGRM", (25.79, 0.3959, 33.83)),
            ("M2", "m2", "+ SpGRM", (25.97, 0.3987, 34.20)),
            ("M3", "m3", "+ SeGRM + sem. loss", (26.23, 0.4025, 34.66)),
            ("M4", "m4", "+ SeGRM, SpGRM sequential + sem. loss", (26.11, 0.4008, 34.52)),
            ("M5", "m5", "+ SeGRM, SpGRM parallel + sem. loss", (26.33, 0.4048, 35.21)),
            # no paper figures: M5 as the released code builds its layers (the paper's text has X + Z_se + Z_sp)
            ("M5, released body", "m5_released", "M5, each layer wrapped in the released code's 1x1 conv-BN-ReLU (AE)", None),
        ],
        # the paper's claims about Table 1, each judged by `rsmp tables` over seeds
        "orderings": [("M5 > M0 (RSMPNet beats its UNet)", [("m5", "m0")]),
                      ("parallel > sequential (M5 > M4)", [("m5", "m4")]),
                      ("each module helps (M1, M2 > M0; M3 > M1)", [("m1", "m0"), ("m2", "m0"), ("m3", "m1")]),
                      ("M5 with the released code's layer body > M0", [("m5_released", "m0")])],
        # where each relationship-layer row's gap to the UNet comes from (not a claim of the paper)
        "class_gaps": [(variant, "m0") for variant in ("m1", "m2", "m3", "m4", "m5", "m5_released")],
    },
    "lambda": {
        "title": "Loss weight lambda_M on M5 (paper Table 2)",
        "summary_label": "M5, lambda {}",  # its rows' labels in `rsmp summary` (README)
        "rows": [
            ("0.1", "m5_lambda0.1", "", (25.95, 0.3988, 34.45)),
            ("0.3", "m5", "", (26.33, 0.4048, 35.21)),
            ("0.5", "m5_lambda0.5", "", (26.13, 0.4005, 34.87)),
            ("0.7", "m5_lambda0.7", "", (26.24, 0.4028, 34.92)),
            ("0.9", "m5_lambda0.9", "", (25.87, 0.3983, 34.64)),
        ],
        "orderings": [("lambda 0.3 best", [("m5", f"m5_lambda{lam}") for lam in (0.1, 0.5, 0.7, 0.9)])],
    },
    "comparison": {
        "title": "Comparison (paper Table 3)",
        "figures": ("iou", "acc"),  # per-class bars, the paper's Figs. 6-7
        "panels": True,  # links the paper's Figs. 8-9 that `rsmp figures` made from the run directories
        "rows": [
            ("No Prediction", "no_prediction", "argmax of the input map", (16.69, 0.2777, 21.48)),
            ("SSCNav", "sscnav", "SSCNav's completion net, H/8 bottleneck", (23.35, 0.3621, 31.37)),
            # our deviation, no paper figures: SSCNav's init freezes its encoder within the cpu budget
            ("SSCNav, zero-init", "sscnav_zero_init", "the same, each block's last BN starting at 0 (ours)", None),
            # no paper figures: SSCNav with its own input encoding, optimiser and batch (its train_cmplt.py)
            ("SSCNav, its recipe", "sscnav_recipe", "the same net, SSCNav's one-hot input, Adam 1e-3 + wd, poly, batch 4", None),
            ("SSCNav, its recipe, zero-init", "sscnav_recipe_zero_init", "SSCNav's recipe, each block's last BN at 0 (ours)", None),
            # no paper figures: the same with void counted in the loss (the paper's metric scores void)
            ("SSCNav, its recipe, zero-init, void in loss", "sscnav_recipe_zero_init_void",
             "the same, void counted in its cross-entropy (ours)", None),
            ("L2M", "m0", "UNet-ResNet18", (24.87, 0.3845, 33.18)),
            ("Ours (M5)", "m5", "RSMPNet", (26.33, 0.4048, 35.21)),
        ],
        # Table 3's claim, once with each SSCNav row in the chain
        "orderings": [(label, [("m5", "m0"), ("m0", sscnav), (sscnav, "no_prediction")]) for label, sscnav in (
            ("RSMPNet > L2M > SSCNav > No Prediction", "sscnav"),
            ("the same with SSCNav zero-init", "sscnav_zero_init"),
            ("the same with SSCNav's recipe", "sscnav_recipe"),
            ("the same with SSCNav's recipe, zero-init", "sscnav_recipe_zero_init"),
            ("the same with SSCNav's recipe, zero-init, void in loss", "sscnav_recipe_zero_init_void"))],
        "deterministic": ("no_prediction",),
    },
    # beyond the paper (issue 31, docs/models.md): relationship reasoning whose rows reach the unobserved
    # cells, each beside the control that has its extra heads and losses without the propagation
    "relation": {
        "title": "Relationships that reach the unobserved cells (beyond the paper, issue 31)",
        "rows": [
            ("M0", "m0", "UNet-ResNet18 (L2M)", (24.87, 0.3845, 33.18)),
            ("M5", "m5", "RSMPNet: M_p from the input map", (26.33, 0.4048, 35.21)),
            ("M0 + class heads", "m0_heads", "control: a class head and its CE on every block, no propagation", None),
            ("M5, belief M_p", "m5_belief_hard", "unobserved nodes take the argmax of their block's class head", None),
            *((f"M5, belief M_p, head weight {w}", f"m5_belief_hard_head{w}",
               f"the same, the heads' cross-entropy weighted {w} (not 1; chosen on val)", None) for w in HEAD_WEIGHTS),
            *((f"{label}, rate {rate:g}", f"{base}_lr{rate:g}", f"the same at learning rate {rate:g} (the protocol's: "
               "chosen for M0 alone)", None) for label, base in (("M0", "m0"), ("M5", "m5")) for rate in RATES),
            ("M5, gated layers", "m5_gated", "the paper's layers, each module's output gated per channel from 0 "
             "(starts as M0)", None),
            ("M0 + affinity loss", "m0_affinity", "control: Context Prior's codes and loss at up0, no propagation", None),
            ("M5, feature affinity", "m5_affinity", "SeGRM over softmax(q k^T) of feature codes (Context Prior)", None),
        ],
        "orderings": [("belief M_p > M0 and > its control", [("m5_belief_hard", "m0"), ("m5_belief_hard", "m0_heads")]),
                      ("feature affinity > M0 and > its control", [("m5_affinity", "m0"), ("m5_affinity", "m0_affinity")])],
        "class_gaps": [("m5_belief_hard", "m0"), ("m5_affinity", "m0")],
        # issue 31 item 5: the variant taken to cpu_wide is the best of these on val
        "choose_on_val": ("m5_belief_hard", *(f"m5_belief_hard_head{w}" for w in HEAD_WEIGHTS), "m5_gated",
                          "m5_affinity"),
    },
}

# Every variant the tables need, in the order `rsmp ablation` runs them (the lambda sweep last).
ABLATION = tuple(dict.fromkeys(variant for name in ("ablation", "comparison", "lambda")
                               for _, variant, _, _ in TABLES[name]["rows"]))
