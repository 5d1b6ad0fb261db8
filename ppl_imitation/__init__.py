"""ppl_imitation: Bayesian imitation in reinforcement learning (Price & Boutilier, IJCAI 2003).

Modules: `posterior` (closed-form imitation posterior), `model` (NumPyro oracle),
`domains`, `planning`, `agents`, `harness`, `experiments`, `results`, `plots`, `cli`.
"""

import importlib.metadata

try:
    __version__ = importlib.metadata.version("ppl-imitation")  # one version: pyproject.toml
except importlib.metadata.PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"
