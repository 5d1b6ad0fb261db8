"""The agents of docs/agents.md §3 behind one interface (`base.py`), and their registry.

`make_agent(name, learner, **settings)` builds an agent for the learner domain;
`AGENT_NAMES` lists the names, `default_settings(name)` the settings with their defaults.
"""

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from ppl_imitation.inference.posterior import METHODS
from ppl_imitation.learning.agents.base import (
    Agent,
    FullSweep,
    Knowledge,
    Observation,
    PrioritizedSweep,
    epsilon_greedy,
    make_knowledge,
    random_argmax,
)
from ppl_imitation.learning.agents.bayesian_exploration import (
    BayesianExploration,
    myopic_vpi,
)
from ppl_imitation.learning.agents.dynamics import DynamicsPosterior, ModelState, PosteriorState
from ppl_imitation.learning.agents.implicit_imitation import (
    ImplicitImitation,
    ImplicitImitationState,
)
from ppl_imitation.learning.agents.oracle import Oracle, OracleState
from ppl_imitation.learning.agents.posterior_mean import EpsilonGreedy
from ppl_imitation.learning.agents.posterior_sampling import (
    PosteriorSampling,
)
from ppl_imitation.learning.domains import Domain

__all__ = [
    "AGENTS",
    "AGENT_NAMES",
    "EPSILON",
    "EPSILON_GREEDY_AGENTS",
    "PRIOR",
    "AgentSpec",
    "Agent",
    "BayesianExploration",
    "DynamicsPosterior",
    "EpsilonGreedy",
    "FullSweep",
    "ImplicitImitation",
    "ImplicitImitationState",
    "Knowledge",
    "Observation",
    "Oracle",
    "OracleState",
    "PosteriorSampling",
    "ModelState",
    "PosteriorState",
    "PrioritizedSweep",
    "default_settings",
    "describe_agent",
    "epsilon_greedy",
    "make_agent",
    "make_knowledge",
    "myopic_vpi",
    "random_argmax",
]


def _check_epsilon(epsilon: float) -> float:
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon!r}")
    return float(epsilon)


def _check_positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 < value < math.inf:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _check_int(name: str, value: int, smallest: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < smallest:
        raise ValueError(f"{name} must be an integer >= {smallest}, got {value!r}")
    return value


def _check_flag(name: str, value: bool) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return value


# The settings of the agents, in groups, with their defaults: their one home, the agents'
# classes take them from here (**reconstructed** where the paper is silent: docs/agents.md
# §3.3, §3.4, §3.7).
EPSILON = {"epsilon": 0.1}
# The learner's belief in the domain's locally uniform prior: pseudo-counts per supported slot
# (**reconstructed**: docs/agents.md §3).
PRIOR = {"prior_strength": 1.0}
PRIORITIZED_SWEEPING = {"ps_backups": 10, "ps_threshold": 1e-3}
EXPLORATION = {"num_mdps": 5, "resample_every": 200, "redraw_sweeps": 1}
# A fresh sample every 10 steps (**reconstructed**: Strens 2000 redraws each episode or every
# fixed number of steps; on FlagWorld, 4 runs x 2000 steps, holding a sample for 50 or 200
# steps left PSRL near 0 reward, 10 steps did about as well as BE), solved by 500 sweeps from
# the previous values (γ^500 < 0.007 at 0.99).
POSTERIOR_SAMPLING = {"resample_every": 10, "redraw_sweeps": 500}
IMITATION = {  # the likelihood's defaults are DynamicsPosterior's; one mentor
    "mentor_likelihood": DynamicsPosterior.mentor_likelihood,
    "num_likelihood_samples": DynamicsPosterior.num_likelihood_samples,
    "coupled": DynamicsPosterior.coupled,
    "num_mentors": 1,
    "none_of_the_above": DynamicsPosterior.none_of_the_above,
}


def _prioritized_sweep(settings: dict) -> PrioritizedSweep:
    if not settings["ps_threshold"] >= 0.0:
        raise ValueError(f"ps_threshold must be >= 0, got {settings['ps_threshold']!r}")
    return PrioritizedSweep(
        num_backups=_check_int("ps_backups", settings["ps_backups"], 0),
        threshold=float(settings["ps_threshold"]),
    )


def _observer_posterior(settings: dict) -> DynamicsPosterior:
    """The observer-only posterior with the agent's prior."""
    return DynamicsPosterior(
        prior_strength=_check_positive("prior_strength", settings["prior_strength"])
    )


def _imitation_posterior(settings: dict) -> DynamicsPosterior:
    likelihood, num_mentors = settings["mentor_likelihood"], settings["num_mentors"]
    if likelihood not in METHODS:
        raise ValueError(
            f"mentor_likelihood must be one of {', '.join(METHODS)}, got {likelihood!r}"
        )
    if _check_int("num_mentors", num_mentors, 1) > 1 and likelihood != "exact":
        raise ValueError(
            f"mentor_likelihood must be 'exact' with num_mentors = {num_mentors} (the joint "
            f"posterior of several mentors is exact only), got {likelihood!r}"
        )
    return dataclasses.replace(
        _observer_posterior(settings),
        num_mentors=num_mentors,
        mentor_likelihood=likelihood,
        num_likelihood_samples=_check_int(
            "num_likelihood_samples", settings["num_likelihood_samples"], 1
        ),
        coupled=_check_flag("coupled", settings["coupled"]),
        none_of_the_above=_check_flag("none_of_the_above", settings["none_of_the_above"]),
    )


def _sampled_mdps(settings: dict) -> dict:
    """The settings that BE/BEBI and PSRL/PSBI share, checked."""
    return {
        "planner": _prioritized_sweep(settings),
        "resample_every": _check_int("resample_every", settings["resample_every"], 1),
        "redraw_sweeps": _check_int("redraw_sweeps", settings["redraw_sweeps"], 0),
    }


def _bayesian_exploration(
    name: str, posterior: DynamicsPosterior, settings: dict
) -> BayesianExploration:
    return BayesianExploration(
        name=name,
        posterior=posterior,
        num_mdps=_check_int("num_mdps", settings["num_mdps"], 1),
        **_sampled_mdps(settings),
    )


def _posterior_sampling(name: str, posterior: DynamicsPosterior, settings: dict):
    return PosteriorSampling(name=name, posterior=posterior, **_sampled_mdps(settings))


def _epsilon_greedy(name: str, planner, settings: dict, posterior) -> EpsilonGreedy:
    return EpsilonGreedy(
        name=name, planner=planner, epsilon=_check_epsilon(settings["epsilon"]), posterior=posterior
    )


def _implicit_imitation(settings: dict) -> ImplicitImitation:
    if not settings["confidence_z"] >= 0.0:
        raise ValueError(f"confidence_z must be >= 0, got {settings['confidence_z']!r}")
    return ImplicitImitation(
        planner=_prioritized_sweep(settings),
        epsilon=_check_epsilon(settings["epsilon"]),
        confidence_z=float(settings["confidence_z"]),
        observer=_observer_posterior(settings),
    )


class AgentSpec(NamedTuple):
    """One agent of the registry.

    Fields:
        doc: what the agent is, in one line.
        defaults: its settings with their defaults, in display order.
        build: `build(learner, settings) -> Agent`, `settings` complete.
    """

    doc: str
    defaults: dict
    build: Callable[[Domain, dict], Agent]


def _observer_and_imitator(
    names: tuple[str, str], doc: str, defaults: dict, build: Callable
) -> dict[str, AgentSpec]:
    """Two entries: `build(name, posterior, settings)` on the observer posterior (the first
    name, `doc`) and the same agent on the imitation posterior, with the imitation settings too
    (the second name)."""
    observer, imitator = names
    return {
        observer: AgentSpec(doc, defaults, lambda _, s: build(observer, _observer_posterior(s), s)),
        imitator: AgentSpec(
            f"{observer} on the imitation posterior (Price & Boutilier 2003, Eq. 3-5).",
            defaults | IMITATION,
            lambda _, s: build(imitator, _imitation_posterior(s), s),
        ),
    }


AGENTS: dict[str, AgentSpec] = {
    "Oracle": AgentSpec(
        "Knows the true dynamics, solved exactly; greedy.",
        {},
        lambda learner, _: Oracle(probs=jnp.asarray(learner.probs, jnp.result_type(float))),
    ),
    "EGBS": AgentSpec(
        "Posterior mean, one full Bellman sweep every step, ε-greedy.",
        EPSILON | PRIOR,
        lambda _, s: _epsilon_greedy("EGBS", FullSweep(), s, _observer_posterior(s)),
    ),
    "EGPS": AgentSpec(
        "Posterior mean, prioritized sweeping, ε-greedy.",
        EPSILON | PRIORITIZED_SWEEPING | PRIOR,
        lambda _, s: _epsilon_greedy("EGPS", _prioritized_sweep(s), s, _observer_posterior(s)),
    ),
    **_observer_and_imitator(
        ("BE", "BEBI"),
        "Sampled MDPs with prioritized sweeping each, argmax E[Q] + myopic VPI (Dearden 1999).",
        EXPLORATION | PRIORITIZED_SWEEPING | PRIOR,
        _bayesian_exploration,
    ),
    "EGBI": AgentSpec(
        "Imitation-posterior mean (Eq. 3), prioritized sweeping, ε-greedy.",
        EPSILON | PRIORITIZED_SWEEPING | PRIOR | IMITATION,
        lambda _, s: _epsilon_greedy("EGBI", _prioritized_sweep(s), s, _imitation_posterior(s)),
    ),
    "EGNBI": AgentSpec(
        "Implicit imitation: augmented backup with confidence test (Price & Boutilier 1999).",
        EPSILON | PRIORITIZED_SWEEPING | PRIOR | {"confidence_z": 1.96},
        lambda _, s: _implicit_imitation(s),
    ),
    **_observer_and_imitator(
        ("PSRL", "PSBI"),
        "One sampled MDP, held and solved between redraws, greedy (Strens 2000).",
        POSTERIOR_SAMPLING | PRIORITIZED_SWEEPING | PRIOR,
        _posterior_sampling,
    ),
}

AGENT_NAMES: tuple[str, ...] = tuple(AGENTS)
EPSILON_GREEDY_AGENTS: tuple[str, ...] = tuple(
    n for n, a in AGENTS.items() if "epsilon" in a.defaults
)  # the agents that take an ε


def _spec(name: str) -> AgentSpec:
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; valid choices: {', '.join(AGENT_NAMES)}")
    return AGENTS[name]


def default_settings(name: str) -> dict[str, object]:
    """The settings of agent `name` with their defaults, e.g. `{"epsilon": 0.1}`."""
    return dict(_spec(name).defaults)


def describe_agent(name: str) -> str:
    """One line: what agent `name` is, and its settings with their defaults."""
    settings = ", ".join(f"{k}={v}" for k, v in default_settings(name).items())
    return _spec(name).doc + (f" Settings: {settings}." if settings else "")


def make_agent(name: str, learner: Domain, **settings) -> Agent:
    """The agent `name` (`AGENT_NAMES`) for the learner domain, with keyword `settings`.

    The Oracle takes the learner's true dynamics; the others only what `Knowledge` holds.
    Raises ValueError on an unknown name or setting, or a bad value, naming the valid ones.
    """
    valid = default_settings(name)
    for key in settings:
        if key not in valid:
            choices = ", ".join(valid) or "none"
            raise ValueError(
                f"unknown setting {key!r} for agent {name!r}; valid choices: {choices}"
            )
    return _spec(name).build(learner, valid | settings)
