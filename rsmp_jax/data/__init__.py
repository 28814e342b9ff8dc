"""rsmp_jax.data: episodes on disk and the map dataset.

`mcap_io` (episodes as ROS 2 MCAP files), `mpcat40` (MP3D categories -> our 27 classes),
`shards` (one compressed .npz of samples), `build` (`rsmp build-dataset`: episodes -> shards +
manifest, resumable), `dataset` (`open_split` and seeded batches: the training contract),
`stats` (per-class statistics, previews). See docs/mapping.md.
"""
