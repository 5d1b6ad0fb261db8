"""ppl_imitation: Bayesian imitation in reinforcement learning (Price & Boutilier, IJCAI 2003).

Modules, in three kinds (docs/ARCHITECTURE.md):

* the posterior and its oracle: `problem` (one checked posterior problem), `posterior` (the
  closed-form imitation posterior, built on `likelihood`, the mentor's likelihood, and
  `gamma`, the Gamma draws), `model` (the exact joint model in NumPyro, the oracle),
  `sparse_dirichlet`, `testing` (the kit that checks an outside implementation),
  `validation_metrics` (the validation yardstick) and `validation_reports` (its reports'
  figures and plumbing);
* learning: `domains`, `environment` (the domains as pure environments), `gym` (as Gymnasium
  environments), `planning`, `agents`, `world` (the learner's environment and the
  mentors), `harness` (vectorised runs);
* the study: `experiments` (the registry), `reproduce`, `tuning`, `findings`, `results`,
  `outputs` (safe writes), `plots`, `gridplot`, `study` (the whole study on a Dask cluster)
  and `cli`.

Importing the package registers the Gymnasium environments `ppl_imitation/<domain>-v0`, one
per name of `domains.DOMAIN_NAMES` (nothing of JAX is imported until `gymnasium.make`).
"""

import importlib.metadata

import gymnasium

from ppl_imitation.domains import DOMAIN_NAMES

try:
    __version__ = importlib.metadata.version("ppl-imitation")  # one version: pyproject.toml
except importlib.metadata.PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"


def _register_environments() -> None:
    for name in DOMAIN_NAMES:
        env_id = f"ppl_imitation/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, "ppl_imitation.gym:DomainEnv", kwargs={"domain": name})


_register_environments()
