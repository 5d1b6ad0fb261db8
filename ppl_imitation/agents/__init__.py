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
from ppl_imitation.agents.bayesian_exploration import (
    BayesianExploration,
    BayesianExplorationState,
    myopic_vpi,
)
from ppl_imitation.agents.dynamics import DynamicsPosterior, PosteriorState
from ppl_imitation.agents.implicit_imitation import ImplicitImitation, ImplicitImitationState
from ppl_imitation.agents.oracle import Oracle, OracleState
from ppl_imitation.agents.posterior_mean import EpsilonGreedy, EpsilonGreedyState
from ppl_imitation.domains import Domain
from ppl_imitation.posterior import METHODS

__all__ = [
    "AGENT_NAMES",
    "Agent",
    "BayesianExploration",
    "BayesianExplorationState",
    "DynamicsPosterior",
    "EpsilonGreedy",
    "EpsilonGreedyState",
    "FullSweep",
    "ImplicitImitation",
    "ImplicitImitationState",
    "Knowledge",
    "Observation",
    "Oracle",
    "OracleState",
    "PosteriorState",
    "PrioritizedSweep",
    "agent_settings",
    "describe_agent",
    "epsilon_greedy",
    "make_agent",
    "make_knowledge",
    "myopic_vpi",
    "random_argmax",
]


# Posterior sampling (beyond the paper): a fresh sample every 10 steps (**reconstructed**:
# Strens 2000 redraws each episode or every fixed number of steps; on FlagWorld, 4 runs x
# 2000 steps, holding a sample for 50 or 200 steps left PSRL near 0 reward, 10 steps did
# about as well as BE), solved by 500 sweeps from the previous values (γ^500 < 0.007 at 0.99).
PSRL_RESAMPLE_EVERY = 10
PSRL_REDRAW_SWEEPS = 500


def _check_epsilon(epsilon: float) -> float:
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon!r}")
    return float(epsilon)


def _check_int(name: str, value: int, smallest: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < smallest:
        raise ValueError(f"{name} must be an integer >= {smallest}, got {value!r}")
    return value


def _prioritized_sweep(ps_backups: int, ps_threshold: float) -> PrioritizedSweep:
    if not ps_threshold >= 0.0:
        raise ValueError(f"ps_threshold must be >= 0, got {ps_threshold!r}")
    return PrioritizedSweep(
        num_backups=_check_int("ps_backups", ps_backups, 0), threshold=float(ps_threshold)
    )


def _imitation_posterior(
    mentor_likelihood: str,
    num_likelihood_samples: int,
    coupled: bool,
    num_mentors: int,
    none_of_the_above: bool,
) -> DynamicsPosterior:
    if mentor_likelihood not in METHODS:
        raise ValueError(
            f"mentor_likelihood must be one of {', '.join(METHODS)}, got {mentor_likelihood!r}"
        )
    for name, flag in (("coupled", coupled), ("none_of_the_above", none_of_the_above)):
        if not isinstance(flag, bool):
            raise ValueError(f"{name} must be True or False, got {flag!r}")
    if _check_int("num_mentors", num_mentors, 1) > 1 and mentor_likelihood != "exact":
        raise ValueError(
            f"mentor_likelihood must be 'exact' with num_mentors = {num_mentors} (the joint "
            f"posterior of several mentors is exact only), got {mentor_likelihood!r}"
        )
    return DynamicsPosterior(
        imitation=True,
        mentor_likelihood=mentor_likelihood,
        num_likelihood_samples=_check_int("num_likelihood_samples", num_likelihood_samples, 1),
        coupled=coupled,
        num_mentors=num_mentors,
        none_of_the_above=none_of_the_above,
    )


def _bayesian_exploration(
    name,
    posterior,
    num_mdps,
    resample_every,
    redraw_sweeps,
    ps_backups,
    ps_threshold,
    hold_sample=False,
) -> BayesianExploration:
    return BayesianExploration(
        name=name,
        posterior=posterior,
        planner=_prioritized_sweep(ps_backups, ps_threshold),
        num_mdps=_check_int("num_mdps", num_mdps, 1),
        resample_every=_check_int("resample_every", resample_every, 1),
        redraw_sweeps=_check_int("redraw_sweeps", redraw_sweeps, 0),
        hold_sample=hold_sample,
    )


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
    planner = _prioritized_sweep(ps_backups, ps_threshold)
    return EpsilonGreedy(name="EGPS", planner=planner, epsilon=_check_epsilon(epsilon))


def _be(
    learner: Domain,
    *,
    num_mdps: int = 5,
    resample_every: int = 200,
    redraw_sweeps: int = 1,
    ps_backups: int = 10,
    ps_threshold: float = 1e-3,
) -> BayesianExploration:
    """Sampled MDPs with prioritized sweeping each, argmax E[Q] + myopic VPI (Dearden 1999)."""
    return _bayesian_exploration(
        "BE",
        DynamicsPosterior(),
        num_mdps,
        resample_every,
        redraw_sweeps,
        ps_backups,
        ps_threshold,
    )


def _bebi(
    learner: Domain,
    *,
    num_mdps: int = 5,
    resample_every: int = 200,
    redraw_sweeps: int = 1,
    ps_backups: int = 10,
    ps_threshold: float = 1e-3,
    mentor_likelihood: str = "sampled",
    num_likelihood_samples: int = 10,
    coupled: bool = True,
    num_mentors: int = 1,
    none_of_the_above: bool = False,
) -> BayesianExploration:
    """BE on the imitation posterior (Price & Boutilier 2003, Eq. 3-5)."""
    return _bayesian_exploration(
        "BEBI",
        _imitation_posterior(
            mentor_likelihood, num_likelihood_samples, coupled, num_mentors, none_of_the_above
        ),
        num_mdps,
        resample_every,
        redraw_sweeps,
        ps_backups,
        ps_threshold,
    )


def _psrl(
    learner: Domain,
    *,
    resample_every: int = PSRL_RESAMPLE_EVERY,
    redraw_sweeps: int = PSRL_REDRAW_SWEEPS,
    ps_backups: int = 10,
    ps_threshold: float = 1e-3,
) -> BayesianExploration:
    """One sampled MDP, held and solved between redraws, greedy (Strens 2000)."""
    return _bayesian_exploration(
        "PSRL",
        DynamicsPosterior(),
        1,
        resample_every,
        redraw_sweeps,
        ps_backups,
        ps_threshold,
        hold_sample=True,
    )


def _psbi(
    learner: Domain,
    *,
    resample_every: int = PSRL_RESAMPLE_EVERY,
    redraw_sweeps: int = PSRL_REDRAW_SWEEPS,
    ps_backups: int = 10,
    ps_threshold: float = 1e-3,
    mentor_likelihood: str = "sampled",
    num_likelihood_samples: int = 10,
    coupled: bool = True,
    num_mentors: int = 1,
    none_of_the_above: bool = False,
) -> BayesianExploration:
    """PSRL on the imitation posterior (Price & Boutilier 2003, Eq. 3-5)."""
    return _bayesian_exploration(
        "PSBI",
        _imitation_posterior(
            mentor_likelihood, num_likelihood_samples, coupled, num_mentors, none_of_the_above
        ),
        1,
        resample_every,
        redraw_sweeps,
        ps_backups,
        ps_threshold,
        hold_sample=True,
    )


def _egbi(
    learner: Domain,
    *,
    epsilon: float = 0.1,
    ps_backups: int = 10,
    ps_threshold: float = 1e-3,
    mentor_likelihood: str = "sampled",
    num_likelihood_samples: int = 10,
    coupled: bool = True,
    num_mentors: int = 1,
    none_of_the_above: bool = False,
) -> EpsilonGreedy:
    """Imitation-posterior mean (Eq. 3), prioritized sweeping, ε-greedy."""
    return EpsilonGreedy(
        name="EGBI",
        planner=_prioritized_sweep(ps_backups, ps_threshold),
        epsilon=_check_epsilon(epsilon),
        posterior=_imitation_posterior(
            mentor_likelihood, num_likelihood_samples, coupled, num_mentors, none_of_the_above
        ),
    )


def _egnbi(
    learner: Domain,
    *,
    epsilon: float = 0.1,
    ps_backups: int = 10,
    ps_threshold: float = 1e-3,
    confidence_z: float = 1.96,
) -> ImplicitImitation:
    """Implicit imitation: augmented backup with confidence test (Price & Boutilier 1999)."""
    if not confidence_z >= 0.0:
        raise ValueError(f"confidence_z must be >= 0, got {confidence_z!r}")
    return ImplicitImitation(
        planner=_prioritized_sweep(ps_backups, ps_threshold),
        epsilon=_check_epsilon(epsilon),
        confidence_z=float(confidence_z),
    )


_FACTORIES: dict[str, Callable[..., Agent]] = {
    "Oracle": _oracle,
    "EGBS": _egbs,
    "EGPS": _egps,
    "BE": _be,
    "BEBI": _bebi,
    "EGBI": _egbi,
    "EGNBI": _egnbi,
    "PSRL": _psrl,
    "PSBI": _psbi,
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
