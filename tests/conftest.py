"""Shared test configuration: CPU only, and a compile cache shared by the test workers.

The persistent compile cache (`.jax_cache/`, ignored by git) lets the two pytest-xdist
workers, and the subprocesses some tests start, reuse each other's compiled programs; it does
not change any result.
"""

import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
