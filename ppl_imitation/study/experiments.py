"""The experiments of docs/protocol.md §4, as data.

One registry drives the command line, the tests and the notebooks. Each experiment names its
learner domain and its mentors' domains (default: one mentor in
`domains.mentor_domain(domain)`), the default horizon
(**reconstructed**: docs/protocol.md §4), the number of runs, the agents with their settings, and a
tiny `testing` preset that runs in seconds. An experiment may name *variants*: labels for a
registry agent with fixed settings (e.g. `BEBI-1-mentor`), run and plotted as agents of their
own. Tuned ε values live in `tuned_epsilons.json` beside this file: `ppl-imitation tune`
writes its choice to an output file, and `ppl-imitation use-epsilons FILE` copies it here.
"""

import json
from pathlib import Path
from typing import NamedTuple

import jax

from ppl_imitation.learning import agents, domains
from ppl_imitation.learning.agents import EPSILON, EPSILON_GREEDY_AGENTS
from ppl_imitation.learning.domains import mentor_domain

PAPER_AGENTS = ("Oracle", "EGBS", "EGPS", "BE", "BEBI", "EGBI", "EGNBI")
EPSILON_GRID = (0.01, 0.02, 0.05, 0.1, 0.2)
EPSILON_GRID_FROM_0 = (0.0, 0.005, *EPSILON_GRID)  # the sensitivity table's grid
TUNED_EPSILONS_PATH = Path(__file__).with_name("tuned_epsilons.json")
TUNED_EPSILONS_FROM_0_PATH = Path(__file__).with_name("tuned_epsilons_from_0.json")


class Preset(NamedTuple):
    """Size of one reproduction: independent runs per agent and steps per run."""

    runs: int
    steps: int


class Variant(NamedTuple):
    """An agent of one experiment that is a registry agent with fixed settings.

    Fields:
      agent: the registry name (`agents.AGENT_NAMES`).
      settings: keyword settings for `agents.make_agent` (e.g. `{"prior_strength": 10.0}`).
    """

    agent: str
    settings: dict


class Experiment(NamedTuple):
    """One experiment of docs/protocol.md §4.

    Fields:
      name: registry id (the CLI's EXPERIMENT).
      domain: learner domain id (`domains.make_domain`).
      default: the paper's protocol (50 runs, the reconstructed horizon).
      testing: a tiny preset for CI and notebooks.
      agents: agent names run by default, in plotting order.
      settings: per-agent keyword settings passed to `agents.make_agent`.
      finding: what the seed reports, to compare against (or, beyond the paper, the question).
      mentors: the mentors' domains, one mentor each (None: `domains.mentor_domain(domain)`).
      variants: label -> `Variant`: agents of this experiment that are a registry agent with
        fixed settings (`settings[label]` is added on top).
      domain_params: keyword parameters of the learner's and the mentors' domains, the
        world's (a `Setting`'s), the same for every agent.
      setting: the name of the `Setting` this experiment is run under ("" for the defaults).
    """

    name: str
    domain: str
    default: Preset
    testing: Preset
    agents: tuple[str, ...]
    settings: dict[str, dict]
    finding: str
    mentors: tuple[str, ...] | None = None
    variants: dict[str, Variant] = {}
    domain_params: dict = {}
    setting: str = ""


def _paper(
    name: str,
    steps: int,
    finding: str,
    *,
    domain: str | None = None,
    agents: tuple[str, ...] = PAPER_AGENTS,
    settings: dict[str, dict] | None = None,
    mentors: tuple[str, ...] | None = None,
    variants: dict[str, Variant] | None = None,
) -> Experiment:
    """An experiment on the paper's protocol (50 runs of `steps`) with the 4 x 400 preset."""
    return Experiment(
        name=name,
        domain=domain or name,
        default=Preset(runs=50, steps=steps),
        testing=Preset(runs=4, steps=400),
        agents=agents,
        settings=settings or {},
        finding=finding,
        mentors=mentors,
        variants=variants or {},
    )


EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        _paper("loop", 2000, "The imitators perform about as well as the Oracle."),
        _paper("chain", 2000, "The imitators perform about as well as the Oracle."),
        _paper(
            "flagworld",
            5000,
            "BEBI converges fastest, then EGBI; EGNBI beats the unassisted agents early but "
            "misses the optimum; BE beats EGBS and EGPS.",
        ),
        _paper(
            "flagworld-moved-goal",
            5000,
            "Imitation still helps the learner reach its own goal (G2) while the mentor "
            "goes to G1.",
        ),
        _paper(
            "tutoring",
            5000,
            "BEBI and EGBI beat EGNBI, which settles on a sub-optimal policy; BE is "
            "sub-optimal too.",
        ),
        _paper(
            "nosouth",
            3000,
            "The imitators are clearly ahead of BE and the unassisted agents early, BEBI the most.",
        ),
    )
}

# Beyond the paper: one learner watching two mentors at once (docs/model.md §1.4), exact
# joint weights.
_ONE_MENTOR = {"num_mentors": 1, "mentor_likelihood": "exact"}
_TWO_MENTORS = {"num_mentors": 2, "mentor_likelihood": "exact"}
EXPERIMENTS["flagworld-two-mentors"] = _paper(
    "flagworld-two-mentors",
    5000,
    "Beyond the paper (docs/model.md §1.4): the learner's goal is G1; one mentor goes to G1, a "
    "second to G2. Does watching both (exact joint assignment posterior) beat watching the "
    "G1 mentor alone (the -1-mentor variants)?",
    domain="flagworld",
    agents=("Oracle", "BE", "BEBI-1-mentor", "BEBI", "PSBI-1-mentor", "PSBI"),
    settings={"BEBI": _TWO_MENTORS, "PSBI": _TWO_MENTORS},
    mentors=("flagworld", "flagworld-moved-goal"),
    variants={
        "BEBI-1-mentor": Variant("BEBI", _ONE_MENTOR),
        "PSBI-1-mentor": Variant("PSBI", _ONE_MENTOR),
    },
)

# Beyond the paper: a mentor that also moves diagonally, which no N/E/S/W move of the
# learner reproduces (docs/model.md §1.3); BEBI with and without "none of the above".
EXPERIMENTS["flagworld-diagonal"] = _paper(
    "flagworld-diagonal",
    5000,
    "Beyond the paper (docs/model.md §1.3): the mentor (G1) also moves diagonally. Does BEBI "
    "with the ⊥ option (the -none variants) keep the diagonal moves out of its dynamics, "
    "and what do they cost BEBI without it?",
    domain="flagworld",
    agents=("Oracle", "BE", "BEBI", "BEBI-none", "PSBI", "PSBI-none"),
    mentors=("flagworld-diagonal",),
    variants={
        "BEBI-none": Variant("BEBI", {"none_of_the_above": True}),
        "PSBI-none": Variant("PSBI", {"none_of_the_above": True}),
    },
)


# Ablations of BEBI (beyond the paper), on FlagWorld and No-South at the paper's horizons:
# exact vs the paper's sampled w; coupled vs factored draws; 1, 5, 20 sampled MDPs; prior
# strength 0.1, 1, 10 (BE beside BEBI for the prior, which misleads both on No-South).
_ABLATIONS = {
    "likelihood": {
        "BEBI-sampled": Variant("BEBI", {"mentor_likelihood": "sampled"}),
        "BEBI-exact": Variant("BEBI", {"mentor_likelihood": "exact"}),
    },
    "sampling": {
        "BEBI-coupled": Variant("BEBI", {"coupled": True}),
        "BEBI-factored": Variant("BEBI", {"coupled": False}),
    },
    "num-mdps": {f"BEBI-M{m}": Variant("BEBI", {"num_mdps": m}) for m in (1, 5, 20)},
    "prior": {
        f"{agent}-prior-{strength:g}": Variant(agent, {"prior_strength": strength})
        for agent in ("BE", "BEBI")
        for strength in (0.1, 1.0, 10.0)
    },
}
for _domain, _steps in (("flagworld", 5000), ("nosouth", 3000)):
    for _what, _variants in _ABLATIONS.items():
        _name = f"{_domain}-ablation-{_what}"
        EXPERIMENTS[_name] = _paper(
            _name,
            _steps,
            f"Ablation (beyond the paper): BEBI's {_what} on {_domain}.",
            domain=_domain,
            agents=("Oracle", *_variants),
            variants=_variants,
        )


class Setting(NamedTuple):
    """A reconstructed choice made otherwise, for the agents it changes: one column of the
    sensitivity table (docs/protocol.md §4.10). A run under a setting runs only agents it
    changes; the findings take the others from the run of the defaults (paired runs, the
    same bits).

    Fields:
      name: id (`ppl-imitation reproduce EXPERIMENT --setting NAME`).
      choice: what is changed, in a few words.
      experiments: the experiments it is run on.
      agents: the registry agents a run under it runs by default, in plotting order.
      domain_params: parameters of the learner's and the mentors' domains (the world's):
        they change every agent.
      settings: keyword settings (`agents.make_agent`) of every agent that takes them all
        (`{"prior_strength": 0.1}`: every agent with a prior), or of `only`'s agents.
      epsilons: a table of tuned ε in the format of `tuned_epsilons.json` that replaces the
        shipped one (for the agents that take an ε).
      only: the agents `settings` is for, where not every agent that takes them (PSRL and
        PSBI's `resample_every`, which BE and BEBI take too); None: all of those.
    """

    name: str
    choice: str
    experiments: tuple[str, ...]
    agents: tuple[str, ...]
    domain_params: dict = {}
    settings: dict = {}
    epsilons: Path | None = None
    only: tuple[str, ...] | None = None

    @property
    def changes(self) -> tuple[str, ...]:
        """Every registry agent whose results it changes, in registry order (more than
        `agents`: the prior's strength changes PSRL and PSBI too); a finding about one of
        them is judged under the setting only where it was run."""
        if self.domain_params:
            return agents.AGENT_NAMES
        keys = set(self.settings) | ({"epsilon"} if self.epsilons is not None else set())
        return tuple(
            name
            for name in self.only or agents.AGENT_NAMES
            if keys <= set(agents.default_settings(name))
        )


PAPER_EXPERIMENTS = ("loop", "chain", "flagworld", "flagworld-moved-goal", "tutoring", "nosouth")
SAMPLING_AGENTS = ("PSRL", "PSBI")
_WITH_PRIOR = tuple(a for a in PAPER_AGENTS if "prior_strength" in agents.default_settings(a))
SETTINGS: dict[str, Setting] = {
    s.name: s
    for s in (
        Setting(
            f"epsilon-{EPSILON['epsilon']}",
            f"ε = {EPSILON['epsilon']}, untuned",
            PAPER_EXPERIMENTS,
            EPSILON_GREEDY_AGENTS,
            settings=EPSILON,
        ),
        Setting(
            "epsilon-from-0",
            "ε tuned on a grid from 0 (0, 0.005, 0.01, ..., 0.2)",
            PAPER_EXPERIMENTS,
            EPSILON_GREEDY_AGENTS,
            epsilons=TUNED_EPSILONS_FROM_0_PATH,
        ),
        Setting(
            "prior-0.1",
            "prior strength 0.1 (default 1)",
            PAPER_EXPERIMENTS,
            _WITH_PRIOR,
            settings={"prior_strength": 0.1},
        ),
        *(
            Setting(
                f"redraw-{k}",
                f"PSRL and PSBI redraw every {'step' if k == 1 else f'{k} steps'} (default 10)",
                ("flagworld", "tutoring"),
                SAMPLING_AGENTS,
                settings={"resample_every": k},
                only=SAMPLING_AGENTS,
            )
            for k in (1, 50)
        ),
        Setting(
            "reward-on-arrival",
            "FlagWorld's reward on entering the goal (default: for the action taken in it)",
            ("flagworld",),
            PAPER_AGENTS,
            domain_params={"reward_on_arrival": True},
        ),
    )
}


def get_setting(name: str) -> Setting:
    """The registered setting `name`; ValueError listing the valid names otherwise."""
    if name not in SETTINGS:
        raise ValueError(f"setting: unknown name {name!r}; expected one of {', '.join(SETTINGS)}")
    return SETTINGS[name]


def under_setting(experiment: Experiment, name: str) -> Experiment:
    """`experiment` under the setting `name`: its agents are the setting's, with the
    setting's domain parameters and agent settings (ε from its table, when it has one).
    ValueError when the setting is not run on this experiment."""
    setting = get_setting(name)
    if experiment.name not in setting.experiments or experiment.setting:
        raise ValueError(
            f"setting: {name!r} is run on {', '.join(setting.experiments)}, "
            f"not on {experiment.name!r}"
        )
    epsilons = {}
    if setting.epsilons is not None:
        epsilons = tuned_epsilons(setting.epsilons).get(experiment.name, {})
        missing = [a for a in setting.changes if a not in epsilons]
        if missing:
            raise ValueError(
                f"setting: {name!r} has no ε of {', '.join(missing)} on {experiment.name!r} "
                f"in {setting.epsilons}; tune them (`ppl-imitation tune {experiment.name} "
                "--grid ...`) and copy the result there (`use-epsilons FILE --setting "
                f"{name}`)"
            )
    settings = dict(experiment.settings)
    for agent in setting.changes:
        extra = {"epsilon": epsilons[agent]} if agent in epsilons else {}
        settings[agent] = settings.get(agent, {}) | setting.settings | extra
    return experiment._replace(
        agents=setting.agents,
        settings=settings,
        domain_params=experiment.domain_params | setting.domain_params,
        setting=name,
    )


def mentor_domains(experiment: Experiment) -> tuple[str, ...]:
    """The domains of the experiment's mentors, one per mentor."""
    if experiment.mentors is None:
        return (mentor_domain(experiment.domain),)
    return experiment.mentors


def registry_agent(experiment: Experiment, label: str) -> str:
    """The registry name (`agents.AGENT_NAMES`) of the experiment's agent `label`."""
    return experiment.variants[label].agent if label in experiment.variants else label


def get_experiment(name: str) -> Experiment:
    """The registered experiment `name`; ValueError listing the valid names otherwise."""
    if name not in EXPERIMENTS:
        raise ValueError(
            f"experiment: unknown name {name!r}; expected one of {', '.join(EXPERIMENTS)}"
        )
    return EXPERIMENTS[name]


def tuned_epsilons(table: Path | None = None) -> dict[str, dict[str, float]]:
    """Tuned ε per experiment and ε-greedy agent in `table` (default the shipped one, which
    `ppl-imitation use-epsilons` sets)."""
    table = Path(table or TUNED_EPSILONS_PATH)
    if not table.exists():
        return {}
    return json.loads(Path(table).read_text())["epsilons"]


class ResolvedAgent(NamedTuple):
    """An experiment's agent label resolved once (`resolve`): what runs, on what, with which
    settings, and where each setting came from. `reproduce`, the study, the tuning and the
    validation pass this record on; the results' config records its fields.

    Fields:
      experiment: the experiment's name.
      label: the experiment's name for the agent (a registry agent or a variant).
      agent: its registry name (`agents.AGENT_NAMES`).
      settings: every keyword setting of `agents.make_agent`, complete.
      sources: setting -> where its value came from: "registry" (the agent's default),
        "variant", "experiment" (the experiment's or its setting's), "given" (the caller's
        override) or "tuned" (`tuned_epsilons.json`).
      learner: the learner's domain.
      mentors: the mentors' domains, one per mentor.
      domain_params: the parameters of the learner's and the mentors' domains (the
        experiment's, under its setting).
    """

    experiment: str
    label: str
    agent: str
    settings: dict
    sources: dict
    learner: str
    mentors: tuple[str, ...]
    domain_params: dict

    @property
    def given(self) -> dict:
        """The settings that are not the registry's defaults, e.g. `{"epsilon": 0.01}`."""
        return {k: v for k, v in self.settings.items() if self.sources[k] != "registry"}

    def learner_domain(self) -> domains.Domain:
        return domains.make_domain(self.learner, **self.domain_params)

    def build(self) -> tuple[agents.Agent, domains.Domain, list[domains.Domain]]:
        """The agent, its learner domain and the mentors' domains."""
        learner = self.learner_domain()
        mentors = [domains.make_domain(m, **self.domain_params) for m in self.mentors]
        return agents.make_agent(self.agent, learner, **self.settings), learner, mentors


def resolve(experiment: Experiment, label: str, overrides: dict | None = None) -> ResolvedAgent:
    """The experiment's agent `label` resolved: its registry agent's defaults, then the
    variant's settings, the experiment's, `overrides`, and the tuned ε of an ε-greedy agent
    that has none by then. ValueError naming the missing entry when `tuned_epsilons.json`
    has no ε for it."""
    agent = registry_agent(experiment, label)
    variant = experiment.variants.get(label, Variant(agent, {}))
    layers = (
        ("registry", agents.default_settings(agent)),
        ("variant", variant.settings),
        ("experiment", experiment.settings.get(label, {})),
        ("given", overrides or {}),
    )
    settings, sources = {}, {}
    for source, values in layers:
        settings |= values
        sources |= dict.fromkeys(values, source)
    if agent in EPSILON_GREEDY_AGENTS and sources.get("epsilon", "registry") == "registry":
        tuned = tuned_epsilons().get(experiment.name, {})
        if label not in tuned:
            raise ValueError(
                f"epsilon: no tuned ε of {label} on {experiment.name!r} in "
                f"{TUNED_EPSILONS_PATH.name}; tune it (`ppl-imitation tune {experiment.name} "
                f"--agents {label}`) and adopt it (`ppl-imitation use-epsilons FILE`)"
            )
        settings["epsilon"], sources["epsilon"] = tuned[label], "tuned"
    return ResolvedAgent(
        experiment=experiment.name,
        label=label,
        agent=agent,
        settings=settings,
        sources=sources,
        learner=experiment.domain,
        mentors=mentor_domains(experiment),
        domain_params=dict(experiment.domain_params),
    )


def evaluation_key(seed: int) -> jax.Array:
    """Base key of the evaluation runs; shared by all agents (paired seeds)."""
    return jax.random.fold_in(jax.random.key(seed), 0)


def tuning_key(seed: int) -> jax.Array:
    """Base key of the ε-tuning runs: a stream disjoint from `evaluation_key(seed)`."""
    return jax.random.fold_in(jax.random.key(seed), 1)
