"""ppl_imitation: Bayesian imitation in reinforcement learning (Price & Boutilier, IJCAI 2003).

Three wings, each a folder, imports running downward only (docs/ARCHITECTURE.md):

* `inference`: the posterior and its oracle: `problem` (one checked posterior problem),
  `posterior` (the closed-form imitation posterior, built on `likelihood`, the mentor's
  likelihood, and `gamma`, the Gamma draws), `model` (the exact joint model in NumPyro, the
  oracle), `sparse_dirichlet`, `testing` (the kit that checks an outside implementation, on
  the independent closed form of `exact`) and `validation_metrics` (the validation yardstick);
* `learning`, on `inference`: `domains`, `environment` (the domains as pure environments),
  `gym` (as Gymnasium environments), `planning`, `agents`, `world` (the learner's environment
  and the mentors), `harness` (vectorised runs);
* `study`, on both: `experiments` (the registry), `reproduce`, `none_map`, `tuning`,
  `findings`, `sensitivity`, `results`, `outputs` (safe writes), `plots`, `gridplot`,
  `validation_reports`, `runtime`, `study` (the whole study on a Dask cluster) and `cli`.

The two entry points users import keep their short names: `ppl_imitation.posterior` is
`ppl_imitation.inference.posterior` and `ppl_imitation.testing` is
`ppl_imitation.inference.testing` (the same module objects, imported on first use).

Importing the package registers the Gymnasium environments `ppl_imitation/<domain>-v0`, one
per name of `domains.DOMAIN_NAMES` (nothing of JAX is imported until `gymnasium.make`).
"""

import importlib.metadata

import gymnasium

from ppl_imitation.learning.domains import DOMAIN_NAMES

try:
    __version__ = importlib.metadata.version("ppl-imitation")  # one version: pyproject.toml
except importlib.metadata.PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"


def _register_environments() -> None:
    for name in DOMAIN_NAMES:
        env_id = f"ppl_imitation/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id, "ppl_imitation.learning.gym:DomainEnv", kwargs={"domain": name}
            )


_register_environments()
