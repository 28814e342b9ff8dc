"""rsmp_jax.campaign: runs of many configs and the tables over them, above train and eval.

`ablation` (`rsmp ablation`: train and evaluate every variant the map-prediction tables need,
then write them); `commands` (`rsmp ablation`, `rsmp tables`). Tables themselves are written by
rsmp_jax.eval.tables from run directories.
"""
