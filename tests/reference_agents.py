"""Slow, obviously-correct NumPy reference of the Oracle, EGBS, EGPS and the harness loop.

One run is a plain Python loop over steps, in float64, on the slot form of the domains.
Its random numbers are the JAX run's: the same `jax.random` keys, split as `harness.py` and
the agents document, drawn with `jax.random.uniform` on the same shapes; everything else
(models, planning, action choice, environment steps) is NumPy. So a reference run and a
JAX run from the same key take the same actions until float rounding decides something
(ties are decided with the same relative tolerance, `TIE_RTOL`).
"""

from typing import NamedTuple

import jax
import numpy as np

from ppl_imitation.agents import EpsilonGreedy, FullSweep, Oracle, PrioritizedSweep
from ppl_imitation.agents.base import TIE_RTOL
from ppl_imitation.domains import Domain, dense_transitions
from tests import reference


def _uniform(key, shape=()) -> np.ndarray:
    return np.asarray(jax.random.uniform(key, shape), dtype=np.float32)


def argmax_among_ties(scores: np.ndarray, noise: np.ndarray) -> int:
    """The tied-best action (within TIE_RTOL of the best) with the largest noise."""
    best = scores.max()
    tied = [a for a in range(len(scores)) if scores[a] >= best - TIE_RTOL * abs(best)]
    return max(tied, key=lambda a: noise[a])


def q_values(probs, reward, succ, values, gamma) -> np.ndarray:
    """Q [S, A]: Σ_j probs[s, a, j] (reward[s, j] + γ values[succ[s, j]])."""
    return (probs * (reward + gamma * values[succ])[:, None, :]).sum(axis=2)


def exact_q(domain: Domain) -> np.ndarray:
    """Q* [S, A] of a domain's true dynamics, by policy iteration on its dense form."""
    probs = dense_transitions(domain)
    num_states = probs.shape[0]
    reward = np.zeros((num_states, num_states))
    for s in range(num_states):
        for j, t in enumerate(domain.succ[s]):
            if domain.probs[s, :, j].any():
                reward[s, t] = domain.reward[s, j]
    values, _ = reference.policy_iteration(probs, reward, domain.gamma)
    return (probs * (reward[:, None, :] + domain.gamma * values)).sum(axis=2)


class ReferenceOracle:
    """Greedy on the exact Q* of the true dynamics, random ties."""

    def __init__(self, domain: Domain):
        self.q = exact_q(domain)
        self.values = self.q.max(axis=1)

    def act(self, key, s: int) -> int:
        return argmax_among_ties(self.q[s], _uniform(key, self.q[s].shape))

    def update(self, key, s, a, slot, observer_valid, mentor_transitions) -> None:
        pass


class ReferenceEpsilonGreedy:
    """ε-greedy on the posterior mean (prior + counts, normalised), full sweep or PS."""

    def __init__(self, domain: Domain, epsilon, planner, ps_backups=10, ps_threshold=1e-3):
        self.domain = domain
        self.epsilon = np.float32(epsilon)  # compared with a float32 draw, as in JAX
        self.planner = planner
        self.ps_backups, self.ps_threshold = ps_backups, ps_threshold
        self.counts = np.zeros_like(domain.prior)
        self.values = np.zeros(domain.succ.shape[0])
        self.priority = np.zeros(domain.succ.shape[0])

    def model(self) -> np.ndarray:
        alpha = self.domain.prior + self.counts
        return alpha / alpha.sum(axis=2, keepdims=True)

    def act(self, key, s: int) -> int:
        d = self.domain
        q_s = q_values(self.model(), d.reward, d.succ, self.values, d.gamma)[s]
        u = _uniform(key, (len(q_s) + 1,))
        if u[0] < self.epsilon:
            q_s = np.zeros_like(q_s)  # every action ties
        return argmax_among_ties(q_s, u[1:])

    def update(self, key, s, a, slot, observer_valid, mentor_transitions) -> None:
        d = self.domain
        if observer_valid:
            self.counts[s, a, slot] += 1
        model = self.model()
        if self.planner == "sweep":
            self.values = q_values(model, d.reward, d.succ, self.values, d.gamma).max(axis=1)
        else:
            backup = reference.greedy_backup(model, d.reward, d.succ, d.gamma)
            self.values, self.priority, _ = reference.prioritized_sweeping(
                backup, model, d.succ, self.values, self.priority, s,
                self.ps_backups, self.ps_threshold,
            )  # fmt: skip


def reference_agent(agent, learner: Domain):
    """The reference of a JAX agent of `ppl_imitation.agents`, with its settings."""
    if isinstance(agent, Oracle):
        return ReferenceOracle(learner)
    if isinstance(agent, EpsilonGreedy) and isinstance(agent.planner, FullSweep):
        return ReferenceEpsilonGreedy(learner, float(agent.epsilon), "sweep")
    if isinstance(agent, EpsilonGreedy) and isinstance(agent.planner, PrioritizedSweep):
        return ReferenceEpsilonGreedy(
            learner,
            float(agent.epsilon),
            "prioritized",
            ps_backups=agent.planner.num_backups,
            ps_threshold=float(agent.planner.threshold),
        )
    raise ValueError(f"no reference for agent {agent!r}")


def step_environment(u, domain: Domain, s: int, a: int) -> int:
    """The slot reached from `s` under `a`: the first slot whose cumulative probability
    exceeds the uniform draw `u` (never a slot of probability 0)."""
    cdf = np.cumsum(domain.probs[s, a])
    possible = np.flatnonzero(domain.probs[s, a] > 0)
    return int(min(np.searchsorted(cdf, u, side="right"), possible[-1]))


class ReferenceRun(NamedTuple):
    """What a reference run saw, per step [N]: states, actions, slots, rewards, each
    mentor's states [N, J]; and the agent at the end (with its `values`)."""

    s: np.ndarray
    a: np.ndarray
    slot: np.ndarray
    r: np.ndarray
    mentor_s: np.ndarray
    agent: object


def run_reference(key, agent, learner: Domain, mentor, *, num_steps: int) -> ReferenceRun:
    """One run of the JAX `agent`'s reference beside the mentors, keyed as `harness.run`."""
    mentor_domains = [mentor] if isinstance(mentor, Domain) else list(mentor or [])
    key_env, key_mentor, key_agent = jax.random.split(key, 3)
    u = _uniform(key_env, (num_steps,))
    _, key_act, key_update = jax.random.split(key_agent, 3)
    act_keys = jax.random.split(key_act, num_steps)
    update_keys = jax.random.split(key_update, num_steps)
    mentor_act_keys, mentor_u = [], []
    for k in jax.random.split(key_mentor, len(mentor_domains)):
        _, key_mentor_act, key_mentor_env = jax.random.split(k, 3)
        mentor_act_keys.append(jax.random.split(key_mentor_act, num_steps))
        mentor_u.append(_uniform(key_mentor_env, (num_steps,)))
    learner_agent = reference_agent(agent, learner)
    mentors = [ReferenceOracle(m) for m in mentor_domains]
    s, mentor_s = learner.start, [m.start for m in mentor_domains]
    trace = {"s": [], "a": [], "slot": [], "r": [], "mentor_s": []}
    for i in range(num_steps):
        a = learner_agent.act(act_keys[i], s)
        slot = step_environment(u[i], learner, s, a)
        mentor_transitions = []  # (s, slot in the learner's succ) of each observed mentor step
        for j, (m, domain) in enumerate(zip(mentors, mentor_domains, strict=True)):
            m_a = m.act(mentor_act_keys[j][i], mentor_s[j])
            m_t = domain.succ[
                mentor_s[j], step_environment(mentor_u[j][i], domain, mentor_s[j], m_a)
            ]
            if not (domain.reset[mentor_s[j]] or learner.reset[mentor_s[j]]):
                learner_slot = list(learner.succ[mentor_s[j]]).index(m_t)
                mentor_transitions.append((mentor_s[j], learner_slot))
            trace["mentor_s"].append(mentor_s[j])
            mentor_s[j] = int(m_t)
        learner_agent.update(update_keys[i], s, a, slot, not learner.reset[s], mentor_transitions)
        for name, value in (("s", s), ("a", a), ("slot", slot), ("r", learner.reward[s, slot])):
            trace[name].append(value)
        s = int(learner.succ[s, slot])
    return ReferenceRun(
        s=np.array(trace["s"]),
        a=np.array(trace["a"]),
        slot=np.array(trace["slot"]),
        r=np.array(trace["r"]),
        mentor_s=np.array(trace["mentor_s"], dtype=int).reshape(num_steps, len(mentors)),
        agent=learner_agent,
    )
