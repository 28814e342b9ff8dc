"""rsmp_jax.train"""
