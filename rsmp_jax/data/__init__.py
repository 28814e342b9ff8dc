"""rsmp_jax.data: episodes on disk and the map dataset.

`mcap_io` (episodes as ROS 2 MCAP files), `simulated` (`rsmp simulate`: a split's episodes on disk),
`recording` (`rsmp accumulate`: your own recording -> maps), `mpcat40` (MP3D categories -> our 27
classes), `shards` (one compressed .npz of samples), the dataset build (`rsmp build-dataset`):
`plan` (protocols, shards as tasks) -> `samples` (episodes -> maps) -> `manifest` (records) ->
`build` (resumable, parallel), `dataset` (`open_split` and seeded batches: the training
contract), `stats` (per-class statistics, previews), `commands` (the CLI). See docs/mapping.md.
"""
