"""Test configuration: CPU only, float32, and a fixed environment before JAX is imported."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
