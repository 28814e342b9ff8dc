"""rsmp_jax.eval: scores, predictions and tables of trained map predictors.

`metrics` (confusion matrix -> IoU, F1, accuracy), `evaluator` (a split through a cached jitted
apply), `run` (`rsmp eval`: a run directory's model on a split -> metrics JSON + Markdown),
`report` (per-class tables), `figures` (prediction panels, per-class bars), `predict`
(`rsmp predict`), `tables` (the paper's tables from run directories), `commands` (the CLI).
See docs/training.md.
"""
