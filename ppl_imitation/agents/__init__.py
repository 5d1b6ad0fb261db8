"""The agents of SPEC section 3 behind one interface (`base.py`), and their registry.

`make_agent(name, learner, **settings)` builds an agent for the learner domain;
`AGENT_NAMES` lists the names, `agent_settings(name)` the settings with their defaults.
"""

import inspect
from collections.abc import Callable

import jax.numpy as jnp

from ppl_imitation.agents.base import (
    Agent,
    FullSweep,
    Knowledge,
    Observation,
    PrioritizedSweep,
    epsilon_greedy,
    make_knowledge,
    random_argmax,
)
from ppl_imitation.agents.oracle import Oracle, OracleState
from ppl_imitation.agents.posterior_mean import EpsilonGreedy, EpsilonGreedyState
from ppl_imitation.domains import Domain

__all__ = [
    "AGENT_NAMES",
    "Agent",
    "EpsilonGreedy",
    "EpsilonGreedyState",
    "FullSweep",
    "Knowledge",
    "Observation",
    "Oracle",
    "OracleState",
    "PrioritizedSweep",
    "agent_settings",
    "describe_agent",
    "epsilon_greedy",
    "make_agent",
    "make_knowledge",
    "random_argmax",
]


def _check_epsilon(epsilon: float) -> float:
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon!r}")
    return float(epsilon)


def _oracle(learner: Domain) -> Oracle:
    """Knows the true dynamics, solved exactly; greedy."""
    return Oracle(probs=jnp.asarray(learner.probs, jnp.result_type(float)))


def _egbs(learner: Domain, *, epsilon: float = 0.1) -> EpsilonGreedy:
    """Posterior mean, one full Bellman sweep every step, ε-greedy."""
    return EpsilonGreedy(name="EGBS", planner=FullSweep(), epsilon=_check_epsilon(epsilon))


def _egps(
    learner: Domain, *, epsilon: float = 0.1, ps_backups: int = 10, ps_threshold: float = 1e-3
) -> EpsilonGreedy:
    """Posterior mean, prioritized sweeping, ε-greedy."""
    if isinstance(ps_backups, bool) or not isinstance(ps_backups, int) or ps_backups < 0:
        raise ValueError(f"ps_backups must be an integer >= 0, got {ps_backups!r}")
    if not ps_threshold >= 0.0:
        raise ValueError(f"ps_threshold must be >= 0, got {ps_threshold!r}")
    planner = PrioritizedSweep(num_backups=ps_backups, threshold=float(ps_threshold))
    return EpsilonGreedy(name="EGPS", planner=planner, epsilon=_check_epsilon(epsilon))


_FACTORIES: dict[str, Callable[..., Agent]] = {
    "Oracle": _oracle,
    "EGBS": _egbs,
    "EGPS": _egps,
}

AGENT_NAMES: tuple[str, ...] = tuple(_FACTORIES)


def _factory(name: str) -> Callable[..., Agent]:
    if name not in _FACTORIES:
        raise ValueError(f"unknown agent {name!r}; valid choices: {', '.join(AGENT_NAMES)}")
    return _FACTORIES[name]


def agent_settings(name: str) -> dict[str, object]:
    """The settings of agent `name` with their defaults, e.g. `{"epsilon": 0.1}`."""
    parameters = inspect.signature(_factory(name)).parameters.values()
    return {p.name: p.default for p in parameters if p.kind is p.KEYWORD_ONLY}


def describe_agent(name: str) -> str:
    """One line: what agent `name` is, and its settings with their defaults."""
    summary = inspect.getdoc(_factory(name)).splitlines()[0]
    settings = ", ".join(f"{k}={v}" for k, v in agent_settings(name).items())
    return f"{summary}" + (f" Settings: {settings}." if settings else "")


def make_agent(name: str, learner: Domain, **settings) -> Agent:
    """The agent `name` (`AGENT_NAMES`) for the learner domain, with keyword `settings`.

    The Oracle takes the learner's true dynamics; the others only what `Knowledge` holds.
    Raises ValueError on an unknown name or setting, or a bad value, naming the valid ones.
    """
    valid = agent_settings(name)
    for key in settings:
        if key not in valid:
            choices = ", ".join(valid) or "none"
            raise ValueError(
                f"unknown setting {key!r} for agent {name!r}; valid choices: {choices}"
            )
    return _factory(name)(learner, **settings)
