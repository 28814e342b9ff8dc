"""rsmp_jax.sim: procedural houses, an RGB-D-semantic camera, agent motion and episodes.

scene (Scene, scene_seeds) <- canvas + furniture + layout (build_house) <- generate
(generate_scene: built and checked by checks); materials (palette, textures, shading) -> render
(jit ray caster, vmapped over poses); agent (navigable cells, exploring motion) -> simulate
(SimConfig, simulate_episode) -> episode (Episode, numpy only); plan (episode numbering);
preview (PNG of map, trajectory and frames); commands (`rsmp simulate`, `rsmp preview`).
See docs/simulator.md and docs/recording.md.
"""
