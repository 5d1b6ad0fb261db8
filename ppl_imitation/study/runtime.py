"""The JAX process setup of every command and every study worker: the compile cache on disk,
and one JAX CPU device per core."""

import os


def enable_compile_cache() -> None:
    """Keep compiled runs on disk so that a second `reproduce` skips most compile time.

    The folder is `$PPL_IMITATION_CACHE` (default `~/.cache/ppl_imitation/jax`); set it to
    an empty string to disable the cache.
    """
    import jax

    folder = os.environ.get("PPL_IMITATION_CACHE", "~/.cache/ppl_imitation/jax")
    if folder:
        jax.config.update("jax_compilation_cache_dir", os.path.expanduser(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def use_every_core() -> None:
    """One JAX CPU device per core, so that sharded runs use them all (docs/protocol.md §4.9).

    Left as it is when `XLA_FLAGS` already sets a host device count, or when JAX has started
    (a caller that ran JAX before `main`).
    """
    import jax

    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    try:
        jax.config.update("jax_num_cpu_devices", os.cpu_count() or 1)
    except RuntimeError:  # the backends are up already: keep their devices
        pass
