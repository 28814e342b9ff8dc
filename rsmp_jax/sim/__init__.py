"""rsmp_jax.sim: procedural houses, an RGB-D-semantic camera, agent motion and episodes.

scene (Scene, generate_scene, scene_seeds) <- house (layout and furniture rules) + checks;
materials (palette, textures, shading) -> render (jit ray caster, vmapped over poses);
agent (navigable cells, exploring motion) -> episode (Episode, SimConfig, simulate_episode);
preview (PNG of map, trajectory and frames); commands (`rsmp simulate`, `rsmp preview`).
See docs/simulator.md and docs/recording.md.
"""
