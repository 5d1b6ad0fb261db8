"""ppl_imitation: Bayesian imitation in reinforcement learning (Price & Boutilier, IJCAI 2003).

Modules: `posterior` (closed-form imitation posterior), `model` (NumPyro oracle),
`domains`, `environment` (the domains as pure environments), `gym` (as Gymnasium
environments), `planning`, `agents`, `harness`, `experiments`, `results`, `plots`, `study`
(the whole study on a Dask cluster), `cli`.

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
