"""Adding an agent, a domain, an experiment, a finding and a setting (docs/ARCHITECTURE.md,
"Adding an agent, a domain, a finding or a setting"): a toy of each, added through its
registry alone, is picked up by every generic test and runs end to end; and every module
has its own test file.

The toys are what a new module and its one registry entry would be: `make_toy_ring` (the
maker of a domain module), `Toy` (the class of an agent module) and its `AgentSpec`, an
`Experiment` that runs an existing agent beside the toy agent on the toy domain, two
`Finding`s and a `Setting`; and the toy domain's own test material, its loop-built
reference (the `DOMAINS` of `tests/reference.py`). `register` adds them to the registries.
A registry entry in the source is read at import, where `domains`, `agents` and the package
derive their names from the registries (`DOMAIN_NAMES`, `AGENT_NAMES`, the Gymnasium ids);
added at run time, `register` derives those again, which is all such an entry does besides
(`domains.DOMAINS` is the domain registry).

`test_the_generic_tests_pick_up_the_toys` runs the whole suite in a child pytest that
registers the toys first (this file as its plugin: `pytest_configure`), selecting the toys'
cases, so every test that pytest parametrizes over a registry runs on them. The other tests
register the toys with `monkeypatch` and run what loops over a registry inside a test, the
toy agent against its exact expected reward, and a `reproduce` of the toy experiment, its
findings and its setting through the command line.
"""

import ast
import dataclasses
import os
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ppl_imitation
from ppl_imitation.learning import agents, domains, harness
from ppl_imitation.learning.agents.base import Knowledge, Observation, static
from ppl_imitation.learning.domains.base import Domain, check_probability, slot_domain
from ppl_imitation.study import cli, experiments, findings, results, sensitivity, study
from ppl_imitation.study.experiments import Experiment, Preset, Setting
from ppl_imitation.study.findings import EPSILON_ORACLE, MARGIN, MISSES, Comparison, Finding
from tests import reference as ref

ROOT = Path(__file__).resolve().parents[1]

# ---------------------------------------------------------------- the toy domain

TOY_DOMAIN = "toy-ring"
RING = 4  # states 0 → 1 → 2 → 3; 3 is a reset state
WAIT, STEP = 0, 1


def make_toy_ring(*, slip: float = 0.2, gamma: float = 0.9) -> Domain:
    """A ring of four states, start 0: `STEP` moves to the next state w.p. `1 − slip` (stays
    otherwise), `WAIT` stays; state 3 resets to 0 with reward 1. The prior of a state supports
    itself and the next. S = 4, A = 2, T = 2."""
    slip = check_probability("slip", slip)
    s = np.arange(RING)
    dense_probs = np.zeros((RING, 2, RING))
    dense_probs[s, WAIT, s] = 1.0
    dense_probs[s, STEP, s] += slip
    dense_probs[s, STEP, (s + 1) % RING] += 1 - slip
    dense_reward = np.zeros((RING, RING))
    dense_reward[RING - 1, 0] = 1.0
    return slot_domain(
        TOY_DOMAIN,
        support=[[t, (t + 1) % RING] for t in range(RING)],
        dense_probs=dense_probs,
        dense_reward=dense_reward,
        reset=s == RING - 1,
        start=0,
        gamma=gamma,
    )


def toy_ring_reference(slip: float = 0.2) -> ref.DenseDomain:
    """The toy ring by loops, from its description (its test material in `tests/reference.py`
    were it a domain of the package)."""
    probs = np.zeros((RING, 2, RING))
    reward = np.zeros((RING, RING))
    support = np.zeros((RING, RING), dtype=bool)
    reset = np.zeros(RING, dtype=bool)
    for s in range(RING):
        if s == RING - 1:
            reset[s] = True
            probs[s, :, 0] = 1.0
            reward[s, 0] = 1.0
            support[s, 0] = True
            continue
        probs[s, WAIT, s] = 1.0
        probs[s, STEP, s + 1] = 1 - slip
        probs[s, STEP, s] = slip
        support[s, s] = support[s, s + 1] = True
    return ref.DenseDomain(probs, reward, support, reset, 0)


# ---------------------------------------------------------------- the toy agent

TOY_AGENT = "TOY"


class ToyState(NamedTuple):
    """Fields: counts int32 [S, A, T], the transitions it saw (none from a reset state)."""

    counts: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Toy:
    """Steps with probability `p_step`, else waits, whatever it saw; counts what it saw."""

    p_step: float
    name: str = static(TOY_AGENT)

    def init(self, key: jax.Array, knowledge: Knowledge) -> ToyState:
        return ToyState(counts=jnp.zeros(knowledge.prior.shape, jnp.int32))

    def act(self, key: jax.Array, state: ToyState, knowledge: Knowledge, s: jax.Array):
        return jnp.where(jax.random.uniform(key) < self.p_step, STEP, WAIT).astype(jnp.int32)

    def update(self, key: jax.Array, state: ToyState, knowledge: Knowledge, obs: Observation):
        seen = obs.observer_valid.astype(jnp.int32)
        return ToyState(counts=state.counts.at[obs.s, obs.a, obs.slot].add(seen))

    def internals(self, state: ToyState) -> dict[str, jax.Array]:
        return {"counts": state.counts}


def _toy_agent(settings: dict) -> Toy:
    if not 0.0 <= settings["p_step"] <= 1.0:
        raise ValueError(f"p_step must lie in [0, 1], got {settings['p_step']!r}")
    return Toy(p_step=float(settings["p_step"]))


TOY_SPEC = agents.AgentSpec(
    "Steps with probability p_step, else waits (the toy of tests/test_extending.py).",
    {"p_step": 0.5},
    lambda learner, settings: _toy_agent(settings),
)

# ---------------------------------------------------------------- experiment, findings, setting

TOY_EXPERIMENT = Experiment(
    name=TOY_DOMAIN,
    domain=TOY_DOMAIN,
    default=Preset(runs=50, steps=2000),
    testing=Preset(runs=4, steps=200),
    agents=("Oracle", "BE", TOY_AGENT),
    settings={},
    finding="Beyond the paper: BE learns to step around the ring; the toy does not.",
)
TOY_FINDINGS = (
    Finding(
        TOY_DOMAIN,
        "BE beats TOY",
        "BE learns to step: more total reward than TOY.",
        (Comparison("BE", TOY_AGENT, "total"),),
        paper=False,
    ),
    Finding(
        TOY_DOMAIN,
        "TOY misses the optimum",
        "TOY's final reward more than 10% below the Oracle's.",
        (Comparison(TOY_AGENT, EPSILON_ORACLE, "final", MISSES, MARGIN),),
        paper=False,
    ),
)
TOY_SETTING = Setting(
    f"{TOY_DOMAIN}-careful",
    "TOY steps with probability 0.9 (default 0.5)",
    (TOY_DOMAIN,),
    (TOY_AGENT,),
    settings={"p_step": 0.9},
)


def register(setitem, setattr, *, environments: bool = False) -> None:
    """Add the toys to the registries with `setitem(mapping, key, value)` and derive again
    what the registries' modules derive at import (`setattr(module, name, value)`); with
    `environments`, register the toy domain's Gymnasium id as the package's import does."""
    setitem(domains.DOMAINS, TOY_DOMAIN, make_toy_ring)
    setattr(domains, "DOMAIN_NAMES", tuple(domains.DOMAINS))
    setitem(ref.DOMAINS, TOY_DOMAIN, toy_ring_reference)
    setitem(agents.AGENTS, TOY_AGENT, TOY_SPEC)
    setattr(agents, "AGENT_NAMES", tuple(agents.AGENTS))
    setitem(experiments.EXPERIMENTS, TOY_EXPERIMENT.name, TOY_EXPERIMENT)
    setitem(findings.FINDINGS, TOY_DOMAIN, TOY_FINDINGS)
    setitem(experiments.SETTINGS, TOY_SETTING.name, TOY_SETTING)
    if environments:
        setattr(ppl_imitation, "DOMAIN_NAMES", domains.DOMAIN_NAMES)
        ppl_imitation._register_environments()


def pytest_configure(config):
    """As the child's plugin (`-p tests.test_extending`): the toys before any test module is
    imported, as if their entries were in the source."""
    register(
        lambda mapping, key, value: mapping.__setitem__(key, value), setattr, environments=True
    )


@pytest.fixture
def toys(monkeypatch):
    """The toys in the registries for one test."""
    register(monkeypatch.setitem, monkeypatch.setattr)
    monkeypatch.setenv("PPL_IMITATION_CACHE", "")  # keep the test session's compile cache


# ---------------------------------------------------------------- the generic tests


def test_the_generic_tests_pick_up_the_toys(tmp_path):
    """The whole suite with the toys registered first, their cases alone: every registry
    parametrizes some test (domains: the `Domain` conventions, the planners, the functional
    and Gymnasium environments; experiments and settings: the registry checks; findings:
    agrees, differs, cannot tell), and each of the toys' cases passes. Left out: the test
    that runs `reproduce` for every experiment in a fresh process, which reads the registries
    from the source (the toy experiment's `reproduce` is run below, in this process)."""
    report = tmp_path / "report.xml"
    command = [
        sys.executable, "-m", "pytest", "tests", "-p", "tests.test_extending", "-p", "no:xdist",
        "-p", "no:cacheprovider", "-q", "-k", TOY_DOMAIN, f"--junitxml={report}",
        "--ignore=tests/test_extending.py", "--continue-on-collection-errors",
        f"--deselect=tests/study/test_cli.py::test_reproduce_testing_preset_writes_all_outputs[{TOY_DOMAIN}]",
    ]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    result = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert report.is_file(), result.stdout[-3000:] + result.stderr[-3000:]
    cases = {}
    for case in ElementTree.parse(report).iter("testcase"):
        outcome = next((c.tag for c in case if c.tag in ("failure", "error", "skipped")), "passed")
        cases[f"{case.get('classname')}.{case.get('name')}"] = outcome
    toy = {name: outcome for name, outcome in cases.items() if TOY_DOMAIN in name}
    wrong = {name: outcome for name, outcome in toy.items() if outcome in ("failure", "error")}
    assert not wrong, result.stdout[-5000:]
    ran = {name.split("[")[0] for name, outcome in toy.items() if outcome == "passed"}
    for module in (
        "tests.learning.domains.test_base",
        "tests.learning.test_planning",
        "tests.learning.test_environment",
        "tests.learning.test_gym",
        "tests.study.test_experiments",
        "tests.study.test_findings",
    ):
        assert any(name.startswith(module + ".") for name in ran), (module, sorted(toy))
    names = {name.rsplit(".", 1)[1] for name in ran}
    assert {
        "test_matches_loop_reference",
        "test_value_iteration_solves_the_oracle_linear_system",
        "test_every_domain_passes_the_gymnasium_checker",
        "test_every_experiment_builds_its_agents_domains_and_mentors",
        "test_every_setting_is_run_on_registered_experiments_with_registered_agents",
        "test_each_finding_agrees_and_differs",
        "test_each_finding_cannot_tell_at_its_threshold",
    } <= names, sorted(names)


def test_the_toy_agent_is_built_listed_and_checked_through_the_registry(toys, capsys):
    """What loops over the registries inside a test (the agents' registry test, `list`), and
    the registry's checks of the toy's settings."""
    from tests.learning.agents import test_registry
    from tests.study import test_cli

    test_registry.test_registry_builds_every_agent_with_its_default_settings()
    test_cli.test_list_names_every_experiment(capsys)
    test_cli.test_list_columns_align(capsys)
    assert cli.main(["list"]) == 0
    listed = capsys.readouterr().out
    assert agents.describe_agent(TOY_AGENT) in listed and TOY_SETTING.choice in listed
    toy = agents.make_agent(TOY_AGENT, domains.make_domain(TOY_DOMAIN), p_step=0.25)
    assert toy == Toy(p_step=0.25)
    with pytest.raises(ValueError, match="unknown setting 'epsilon' for agent 'TOY'; valid"):
        agents.make_agent(TOY_AGENT, domains.make_domain("chain"), epsilon=0.1)
    with pytest.raises(ValueError, match=r"p_step must lie in \[0, 1\]"):
        agents.make_agent(TOY_AGENT, domains.make_domain("chain"), p_step=1.5)


def _exact_total(policy_step: float, steps: int) -> float:
    """The expected total reward of `steps` steps from the start of an agent that steps with
    probability `policy_step` on the toy ring, by matrix powers of its reference."""
    reference = toy_ring_reference()
    policy = np.array([1 - policy_step, policy_step])
    chain = np.einsum("a,sat->st", policy, reference.probs)  # P_π [S, S]
    reward = (chain * reference.reward).sum(axis=1)  # r_π [S]
    at, total = np.eye(RING)[0], 0.0
    for _ in range(steps):
        total += at @ reward
        at = at @ chain
    return total


def test_the_toy_agent_and_the_oracle_earn_their_exact_expected_reward(toys):
    """On the toy ring, through the harness: the toy agent's and the Oracle's (which always
    steps) mean total reward over 300 runs within 4 standard errors of the exact values."""
    ring = domains.make_domain(TOY_DOMAIN)
    for name, policy_step in ((TOY_AGENT, 0.5), ("Oracle", 1.0)):
        agent = agents.make_agent(name, ring)
        rewards = harness.run_many(jax.random.key(4), agent, ring, ring, num_runs=300, num_steps=60)
        totals = rewards.sum(axis=1)
        se = max(totals.std(ddof=1) / np.sqrt(len(totals)), 1e-3)
        assert abs(totals.mean() - _exact_total(policy_step, 60)) < 4 * se, name


def test_reproduce_runs_the_toy_experiment_its_findings_and_its_setting(toys, tmp_path, capsys):
    """`reproduce` of the toy experiment (the Oracle, BE and the toy agent), its findings,
    `reproduce --setting` of the toy setting (the toy agent alone, stepping w.p. 0.9) and
    the sensitivity table over both, through the command line in this process."""
    out = str(tmp_path)
    assert cli.main(["reproduce", TOY_DOMAIN, "--testing", "--out", out, "--quiet"]) == 0
    base = results.load(tmp_path / TOY_DOMAIN / "results.nc")
    assert list(base["agent"].values) == list(TOY_EXPERIMENT.agents)
    assert dict(base.sizes) == {"agent": 3, "run": 4, "step": 200}
    assert (tmp_path / TOY_DOMAIN / "curves.png").stat().st_size > 10_000
    summary = (tmp_path / TOY_DOMAIN / "summary.txt").read_text()
    assert all(name in summary for name in TOY_EXPERIMENT.agents)
    verdicts = findings.evaluate_all(base)
    assert [v.finding for v in verdicts] == [f.name for f in TOY_FINDINGS]
    capsys.readouterr()
    assert cli.main(["findings", str(tmp_path / TOY_DOMAIN / "results.nc")]) == 0
    assert "BE beats TOY" in capsys.readouterr().out

    args = ["reproduce", TOY_DOMAIN, "--testing", "--setting", TOY_SETTING.name, "--out", out]
    assert cli.main([*args, "--quiet"]) == 0
    changed = results.load(tmp_path / f"{TOY_DOMAIN}@{TOY_SETTING.name}" / "results.nc")
    assert list(changed["agent"].values) == [TOY_AGENT]
    assert sensitivity.setting_of(changed) == TOY_SETTING.name
    names, rows = sensitivity.sensitivity([base, changed])
    assert names == [TOY_SETTING.name, *sensitivity.JUDGINGS]
    assert [r.finding for r in rows] == [f.name for f in TOY_FINDINGS]
    assert all(isinstance(r.settings[TOY_SETTING.name], findings.Verdict) for r in rows)


def test_an_epsilon_greedy_agent_on_a_new_experiment_needs_its_tuned_epsilon(toys):
    """Beyond its registry entry, a new experiment that runs an ε-greedy agent needs that
    agent's tuned ε in `tuned_epsilons.json` (`ppl-imitation tune`, then `use-epsilons`)."""
    greedy = TOY_EXPERIMENT._replace(agents=("Oracle", "EGBS"))
    with pytest.raises(ValueError, match="no tuned ε of EGBS on 'toy-ring'.*ppl-imitation tune"):
        experiments.resolve(greedy, "EGBS")
    assert experiments.resolve(greedy, "EGBS", {"epsilon": 0.1}).given == {"epsilon": 0.1}


def test_a_study_of_the_settings_runs_the_defaults_a_new_setting_is_judged_against(toys):
    jobs = study.plan("settings", testing=True)
    planned = {(j.experiment.name, j.experiment.setting) for j in jobs}
    assert (TOY_DOMAIN, TOY_SETTING.name) in planned
    assert (TOY_DOMAIN, "") in planned


# ---------------------------------------------------------------- the layout


def _modules():
    """Every module of the package and every script of `validation/`, with the test file
    that holds its tests."""
    package = ROOT / "ppl_imitation"
    for path in sorted(package.rglob("*.py")):
        folder, body = path.parent.relative_to(package), ast.parse(path.read_text()).body
        if "sys.modules[__name__]" in path.read_text() or (
            path.name == "__init__.py" and len(body) == 1  # a wing's: its docstring alone
        ):
            continue  # an alias of a stable import path (`test_the_short_paths_are_aliases`)
        if path.name == "__init__.py" and folder != Path("."):
            yield path, ROOT / "tests" / folder / "test_registry.py"
        elif path.name not in ("__init__.py", "__main__.py"):
            yield path, ROOT / "tests" / folder / f"test_{path.stem}.py"
    for path in sorted((ROOT / "validation").glob("*.py")):
        if "__main__" in path.read_text():
            yield path, ROOT / "tests" / "validation" / f"test_{path.stem}.py"


def test_the_short_paths_are_aliases_and_the_wings_import_downward():
    """`ppl_imitation.posterior` and `ppl_imitation.testing`, the documented import paths, are
    the inference wing's modules themselves; no module of a wing imports a higher wing
    (inference, then learning, then study)."""
    import ppl_imitation.posterior
    import ppl_imitation.testing
    from ppl_imitation.inference import posterior, testing

    assert ppl_imitation.posterior is posterior and ppl_imitation.testing is testing
    order = {"inference": 0, "learning": 1, "study": 2}
    upward = []
    for path in (ROOT / "ppl_imitation").rglob("*.py"):
        wing = path.relative_to(ROOT / "ppl_imitation").parts[0]
        for node in ast.walk(ast.parse(path.read_text())):
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            names += [a.name for a in node.names] if isinstance(node, ast.Import) else []
            for name in names:
                parts = name.split(".")
                if parts[0] == "ppl_imitation" and len(parts) > 1 and parts[1] in order:
                    if wing in order and order[parts[1]] > order[wing]:
                        upward.append(f"{path.relative_to(ROOT)}:{node.lineno} {name}")
    assert len(list((ROOT / "ppl_imitation").rglob("*.py"))) > 30 and not upward, upward


def test_every_module_has_its_own_test_file():
    """The tests mirror the package (docs/ARCHITECTURE.md, "Tests"): `ppl_imitation/WING/X.py`
    in `tests/WING/test_X.py`, `ppl_imitation/learning/agents/X.py` and `domains/X.py` in
    `tests/learning/agents/` and `tests/learning/domains/`, each subpackage's registry in its
    `test_registry.py`, the scripts of `validation/` in `tests/validation/` (the package's
    `__init__` and `__main__` are tested through `test_gym.py` and `test_reproduce.py`)."""
    modules = list(_modules())
    assert len(modules) > 30
    missing = [
        f"{path.relative_to(ROOT)} (expected {tests.relative_to(ROOT)})"
        for path, tests in modules
        if not tests.is_file()
    ]
    assert not missing, "modules without their test file: " + ", ".join(missing)
