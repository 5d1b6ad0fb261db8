"""ppl_imitation: Bayesian imitation in reinforcement learning (Price & Boutilier, IJCAI 2003).

Modules: `posterior` (closed-form imitation posterior), `model` (NumPyro oracle),
`domains`, `planning`, `agents`, `harness`, `experiments`, `results`, `plots`, `cli`.
"""

__version__ = "0.1.0"
