"""`rsmp eval`, `rsmp predict`, `rsmp ship`, `rsmp knockout` (see docs/training.md) and `rsmp control`
(docs/control.md): parse the arguments, call rsmp_jax.eval."""

import sys

from rsmp_jax.data.recording_options import add_recording_arguments


def register(subparsers) -> None:
    p = subparsers.add_parser("eval", help="score a run on a split: metrics JSON + per-class Markdown table")
    p.add_argument("--run-dir", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--batch-size", type=int, default=None, help="default: the config's train.eval_batch_size")
    p.set_defaults(run=run_eval)

    p = subparsers.add_parser("predict", help="predicted maps for maps in an .npz or an MCAP recording: an MCAP of "
                                              "world-frame OccupancyGrid + foxglove.Grid, or PNG panels; and an npz "
                                              "of class probabilities")
    p.add_argument("--run-dir", default=None, help="a run directory (its checkpoint) or a shipped-model folder; "
                                                  "default: the model shipped in the package (`rsmp ship`)")
    p.add_argument("--beside", action="append", default=[], metavar="RUN_DIR",
                   help="another model's predictions as one more PNG column (repeatable): a run directory, a "
                        "shipped-model folder, or 'shipped' for the shipped model")
    p.add_argument("input", help='.npz with "map" (N, H, W, 27), optional "labels", "observed" (e.g. a dataset shard, '
                                 'or the maps.npz of `rsmp accumulate`), or an .mcap recording (accumulated as '
                                 '`rsmp accumulate` does, with the same options)')
    p.add_argument("--out", default=None, help="PRED.mcap: per map, the input and the prediction as nav_msgs/"
                                               "OccupancyGrid and foxglove.Grid in the world frame (needs a recording "
                                               "or accumulate's maps.npz); or PRED.png: panels of at most 16 maps "
                                               "(default RUN_DIR/predictions/<input name>.png, for the shipped model "
                                               "predictions/<input name>.png). The probabilities (of the --run-dir "
                                               "model) and the maps' poses go to the same name with .npz")
    p.add_argument("--start", type=int, default=0, help="first map (default 0)")
    p.add_argument("--count", type=int, default=None, help="number of maps (default: every map from --start to "
                                                           "the last; a recording's last frames are its most observed)")
    add_recording_arguments(p)
    p.set_defaults(run=run_predict)

    p = subparsers.add_parser("ship", help="install a finished, test-evaluated run's model as the package's shipped "
                                           "model (rsmp_jax/pretrained/), which `rsmp predict` uses by default")
    p.add_argument("--run-dir", required=True)
    p.add_argument("--out", default=None, help="default: rsmp_jax/pretrained/ of the package")
    p.set_defaults(run=run_ship)

    p = subparsers.add_parser("knockout", help="score a trained model with each relationship module (SeGRM, SpGRM) "
                                               "switched off, everywhere and block by block (nothing retrained)")
    p.add_argument("--run-dir", default=None, help="a run directory or a shipped-model folder; default: the shipped model")
    p.add_argument("--split", default="val")
    p.add_argument("--out", default=None, help="Markdown path (the JSON beside it); default: print only")
    p.set_defaults(run=run_knockout)

    p = subparsers.add_parser("relation-audit", help="the floor of the relationship loss L_A on a dataset (closed "
                                                     "form), and its table beside the committed runs' final L_A")
    audit = p.add_subparsers(dest="audit_command", required=True, metavar="STEP")
    q = audit.add_parser("run", help="the floors for one dataset split, block and pooling mode -> JSON")
    q.add_argument("--data", default="data/maps/cpu", help="a map dataset folder (rsmp build-dataset)")
    q.add_argument("--split", default="train")
    q.add_argument("--block", default="full", help="the network block whose resolution M_p is pooled to")
    q.add_argument("--pooling", default="majority", help="majority or majority_uniform (the modes with hard rows)")
    q.add_argument("--out", required=True, help="JSON path (e.g. experiments/results/relation/audit/NAME.json)")
    q.set_defaults(run=run_relation_audit)
    q = audit.add_parser("probe", help="how much the classes observed anywhere in a map tell about its "
                                       "unobserved cells (an MLP fitted on train, chosen on val, scored on test) -> JSON")
    q.add_argument("--data", default="data/maps/cpu", help="a map dataset folder (rsmp build-dataset)")
    q.add_argument("--targets", default="objects", help="all (every class) or objects (the object classes only)")
    q.add_argument("--out", required=True, help="JSON path (e.g. experiments/results/relation/probe/NAME.json)")
    q.set_defaults(run=run_relation_probe)
    q = audit.add_parser("table", help="the Markdown tables of every audit JSON in --audits and probe JSON in "
                                       "--probes, with the final L_A of the run records in --records (also into "
                                       "--docs between their markers)")
    q.add_argument("--audits", default="experiments/results/relation/audit")
    q.add_argument("--probes", default="experiments/results/relation/probe")
    q.add_argument("--records", default="experiments/results/runs")
    q.add_argument("--out", default="experiments/results/relation/audit.md")
    q.add_argument("--docs", default=None, help="a Markdown file whose audit block is rewritten (docs/models.md)")
    q.set_defaults(run=run_relation_audit_table)

    p = subparsers.add_parser("control", help="the relational control benchmark (docs/control.md): check its rule in "
                                              "every map, score its references, tabulate its runs")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    check = actions.add_parser("check", help="check that the rule holds in every map of a control dataset")
    check.add_argument("--data", default="data/maps/control")
    check.set_defaults(run=run_control_check)
    scored = actions.add_parser("references", help="score the oracle (the ceiling), local-only and No Prediction on "
                                                   "val and test -> JSON + Markdown")
    scored.add_argument("--data", default="data/maps/control")
    scored.add_argument("--out", default="experiments/results/control/references.json")
    scored.set_defaults(run=run_control_references)
    table = actions.add_parser("table", help="the control table: references and every control run's test scores and "
                                             "steps-to-threshold (from the committed records)")
    table.add_argument("--runs", default="experiments/results/runs", help="folder of run directories or their records")
    table.add_argument("--references", default="experiments/results/control/references.json")
    table.add_argument("--out", default="experiments/results/control/control.md",
                       help="Markdown path; the curves figure goes beside it (control-curves.png)")
    table.set_defaults(run=run_control_table)


def run_eval(args) -> None:
    from rsmp_jax.errors import UserError
    from rsmp_jax.eval.report import per_class_table
    from rsmp_jax.eval.run import evaluate_run, metrics_path
    from rsmp_jax.files import check_writable

    if args.batch_size is not None and args.batch_size < 1:
        raise UserError(f"--batch-size must be >= 1, got {args.batch_size}")
    check_writable(metrics_path(args.run_dir, args.split), "--run-dir", folder=False)
    check_writable(metrics_path(args.run_dir, args.split).with_suffix(".md"), "--run-dir", folder=False)
    result = evaluate_run(args.run_dir, args.split, batch_size=args.batch_size)
    sys.stdout.write(per_class_table(result, f"{result['config']} on {args.split}"))
    print(f"\nwrote {metrics_path(args.run_dir, args.split)} and its .md")


def run_predict(args) -> None:
    from rsmp_jax.data.recording_options import recording_options
    from rsmp_jax.eval.predict import predict_file

    recording = recording_options(args) if args.input.endswith(".mcap") else None
    beside = [None if source == "shipped" else source for source in args.beside]
    out, npz = predict_file(args.run_dir, args.input, out=args.out, start=args.start, count=args.count,
                            recording=recording, beside=beside)
    print(f"wrote {out} and {npz} (class probabilities, poses)")


def run_ship(args) -> None:
    from rsmp_jax.eval.shipped import MODEL, ship_run

    out = ship_run(args.run_dir, args.out)
    print(f"installed {args.run_dir} as the shipped model: {out} ({(out / MODEL).stat().st_size / 1e6:.1f} MB "
          f"model.npz, config.json, metrics-test.json, README.md); commit it with `git add {out}`")


def run_knockout(args) -> None:
    from pathlib import Path

    from rsmp_jax.eval.knockout import knockout, knockout_table
    from rsmp_jax.eval.shipped import model_files
    from rsmp_jax.files import check_writable, write_json, write_text

    if args.out is not None:
        check_writable(args.out, "--out", folder=False, inputs=model_files(args.run_dir))
        check_writable(Path(args.out).with_suffix(".json"), "--out", folder=False, inputs=model_files(args.run_dir))
    result = knockout(args.run_dir, args.split)
    text = knockout_table(result, f"Relationship modules switched off: {result['config']} on {args.split}")
    sys.stdout.write(text)
    if args.out is not None:
        write_text(args.out, text)
        write_json(Path(args.out).with_suffix(".json"), result)
        print(f"wrote {args.out} and its .json")


def run_control_check(args) -> None:
    import json
    from pathlib import Path

    from rsmp_jax.data.control_protocols import rule_violations
    from rsmp_jax.data.dataset import open_split
    from rsmp_jax.data.shards import read_shard
    from rsmp_jax.errors import UserError

    manifest = open_split(args.data, "train").manifest
    if "rule" not in manifest:
        raise UserError(f"{args.data}: not a control dataset (its manifest states no rule)")
    count = 0
    for split, entry in manifest["splits"].items():
        open_split(args.data, split)  # checksums
        for shard in entry["shards"]:
            path = Path(args.data) / split / shard["file"]
            arrays = read_shard(path, tuple(manifest["map_shape"]))
            for i in range(len(arrays["map"])):
                problems = rule_violations(arrays["map"][i].astype("float32"), arrays["labels"][i],
                                           arrays["observed"][i], manifest["rule"])
                if problems:
                    raise UserError(f"{path}: map {i} breaks the rule: {'; '.join(problems)}")
                count += 1
    print(f"{args.data}: the rule holds in all {count} maps ({json.dumps(manifest['rule'])})")


def run_control_references(args) -> None:
    from pathlib import Path

    from rsmp_jax.eval.control import reference_record
    from rsmp_jax.files import check_writable, write_json

    check_writable(args.out, "--out", folder=False)
    record = reference_record(args.data)
    write_json(args.out, record)
    for split in ("val", "test"):
        print(split, ", ".join(f"{name}: rule-cell acc {100 * scores['rule']['pixel_acc']:.2f}, mIoU all "
                               f"{100 * scores['all']['mIoU']:.2f}" for name, scores in record[split].items()
                               if name != "guess"))
    print(f"wrote {Path(args.out)}")


def run_control_table(args) -> None:
    import json
    from pathlib import Path

    from rsmp_jax.errors import UserError
    from rsmp_jax.eval.control import control_curves, control_table
    from rsmp_jax.files import check_writable, write_text

    path = Path(args.references)
    if not path.is_file():
        raise UserError(f"--references {path}: no such file; make it with `rsmp control references`")
    figure = Path(args.out).with_name("control-curves.png")
    for out in (args.out, figure):
        check_writable(out, "--out", folder=False)
    record = json.loads(path.read_text())
    text = ("# Relational control benchmark: test scores (docs/control.md)\n\n" + CONTROL_NOTE
            + control_table(record, args.runs))
    if control_curves(record, args.runs, figure):
        text += f"\n![val rule-cell accuracy and training cross-entropy against step]({figure.name})\n"
    write_text(args.out, text)
    sys.stdout.write(text)
    print(f"wrote {args.out}")


CONTROL_NOTE = ("mIoU and accuracy in %, mean ± std over seeds; 'rule cells' are the hidden object's cells, whose "
                "class the far key decides; steps-to-threshold: the first val-curve step at which the run's rule-cell "
                "accuracy reached 0.5 or 0.9 x the oracle's (never: not within the run; guessing one hidden class "
                "gives 1/6). Made by `rsmp control table` from "
                "references.json (`rsmp control references`) and the runs' records.\n\n")


def run_relation_audit(args) -> None:
    from rsmp_jax.eval.relation_audit import audit_split
    from rsmp_jax.files import check_writable, write_json

    check_writable(args.out, "--out", folder=False)
    result = audit_split(args.data, args.split, args.block, args.pooling)
    write_json(args.out, result)
    print(f"{args.data} {args.split} {args.block} {args.pooling}: floor per map {result['floor_per_map']:.4f}, "
          f"one table {result['floor_pooled']:.4f}, pairs A_obj moves {100 * result['dependent_pairs']:.1f} %; "
          f"wrote {args.out}")


def run_relation_probe(args) -> None:
    from rsmp_jax.eval.relation_probe import probe_split
    from rsmp_jax.files import check_writable, write_json

    check_writable(args.out, "--out", folder=False)
    r = probe_split(args.data, args.targets)
    write_json(args.out, r)
    print(f"{args.data} {args.targets}: prior {r['prior']:.3f}, probe {r['probe']:.3f}, ceiling {r['ceiling']:.3f} "
          f"nats a hidden cell (test); information {r['information']:.3f} of {r['possible']:.3f} "
          f"({100 * r['share']:.0f} %); wrote {args.out}")


def run_relation_audit_table(args) -> None:
    import json
    from pathlib import Path

    from rsmp_jax.errors import UserError
    from rsmp_jax.eval.relation_audit import AUDIT_BEGIN, AUDIT_END, audit_table
    from rsmp_jax.eval.relation_probe import PROBE_BEGIN, PROBE_END, probe_table
    from rsmp_jax.eval.summary import replace_block
    from rsmp_jax.files import write_text

    def read(folder, command):
        files = sorted(Path(folder).glob("*.json"))
        if not files:
            raise UserError(f"{folder}: no JSON (make them with `rsmp relation-audit {command}`)")
        return [json.loads(f.read_text()) for f in files]

    text = audit_table(read(args.audits, "run"), args.records)
    probes = probe_table(read(args.probes, "probe"))
    write_text(args.out, "# The L_A audit\n\nWritten by `make tables` (`rsmp relation-audit table`) from "
               f"{args.audits}/*.json (`rsmp relation-audit run`) and the run records in {args.records}.\n\n" + text
               + f"\n## The relation probe\n\nFrom {args.probes}/*.json (`rsmp relation-audit probe`).\n\n" + probes)
    if args.docs is not None:
        docs = replace_block(Path(args.docs).read_text(), text, AUDIT_BEGIN, AUDIT_END)
        write_text(args.docs, replace_block(docs, probes, PROBE_BEGIN, PROBE_END))
    print(f"wrote {args.out}" + (f" and the audit and probe blocks of {args.docs}" if args.docs else ""))
