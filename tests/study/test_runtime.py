"""The JAX process setup (`ppl_imitation.study.runtime`), in fresh processes (it changes JAX's
global
configuration): the compile cache goes where `$PPL_IMITATION_CACHE` says (`~` expanded; the
default under the home folder; an empty value leaves JAX's own setting), and
`use_every_core` gives one CPU device per core unless `XLA_FLAGS` already names a count or
JAX has started."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

CACHE = """
import json, os, sys
import jax
from ppl_imitation.study import runtime

def where():
    return [jax.config.jax_compilation_cache_dir,
            jax.config.jax_persistent_cache_min_compile_time_secs]

seen = {"before": where()}
for case, value in (("empty", ""), ("path", sys.argv[1]), ("tilde", "~/own"), ("unset", None)):
    if value is None:
        os.environ.pop("PPL_IMITATION_CACHE", None)
    else:
        os.environ["PPL_IMITATION_CACHE"] = value
    runtime.enable_compile_cache()
    seen[case] = where()
print(json.dumps(seen))
"""

CORES = """
import json, os, sys
os.cpu_count = lambda: 3  # a machine of three cores
import jax
from ppl_imitation.study import runtime

if sys.argv[1] == "started":
    jax.devices()
runtime.use_every_core()
print(json.dumps(len(jax.devices("cpu"))))
"""


def _child(script, *args, **env):
    """What `script` prints (JSON), run with `args` in a fresh process of this environment
    with `env` changed (a value of None removes the variable)."""
    environment = {k: v for k, v in os.environ.items() if k not in env or env[k] is not None}
    environment |= {k: v for k, v in env.items() if v is not None} | {"JAX_PLATFORMS": "cpu"}
    result = subprocess.run(
        [sys.executable, "-c", script, *map(str, args)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=environment,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_the_compile_cache_goes_where_the_environment_says(tmp_path):
    home, own = tmp_path / "home", tmp_path / "cache"
    seen = _child(
        CACHE,
        own,
        HOME=str(home),
        JAX_COMPILATION_CACHE_DIR=str(tmp_path / "jax's own"),
        JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0.25",
    )
    assert seen["before"] == seen["empty"] == [str(tmp_path / "jax's own"), 0.25]
    assert seen["path"] == [str(own), 1.0]
    assert seen["tilde"] == [str(home / "own"), 1.0]
    assert seen["unset"] == [str(home / ".cache" / "ppl_imitation" / "jax"), 1.0]


@pytest.mark.parametrize(
    "flags, when, devices",
    [
        (None, "fresh", 3),  # one device per core
        ("--xla_force_host_platform_device_count=2", "fresh", 2),  # the count asked for
        (None, "started", 1),  # JAX's backends are up: their one CPU device stays
    ],
)
def test_one_cpu_device_per_core_unless_a_count_is_set_or_jax_has_started(flags, when, devices):
    assert _child(CORES, when, XLA_FLAGS=flags) == devices
