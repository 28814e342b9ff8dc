"""rsmp_jax.models"""
