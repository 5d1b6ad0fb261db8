"""Shared test configuration: fixed seeds, CPU only."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
