"""Slow, obviously-correct NumPy reference of every agent and of the harness loop.

One run is a plain Python loop over steps, in float64, on the slot form of the domains.
Its random numbers are the JAX run's: the same `jax.random` keys, split as `harness.py` and
the agents document, drawn with `jax.random.uniform` on the same shapes, and the Bayesian
agents' Dirichlet draws (sampled MDP rows, Eq. 5's samples) made by the public functions of
`ppl_imitation.inference.posterior` on the same keys and shapes; everything else (counts, weights
for
`mentor_likelihood="exact"`, Eq. 3's mean, VPI, the augmented backup, planning, action
choice, environment steps) is NumPy. So a reference run and a JAX run from the same key take
the same actions until float rounding decides something (ties are decided with the same
relative tolerance, `TIE_RTOL`).
"""

import itertools
from typing import NamedTuple

import jax
import numpy as np
from scipy.special import gammaln

from ppl_imitation.inference import posterior
from ppl_imitation.learning.agents import (
    BayesianExploration,
    DynamicsPosterior,
    EpsilonGreedy,
    FullSweep,
    ImplicitImitation,
    Oracle,
    PosteriorSampling,
    PrioritizedSweep,
)
from ppl_imitation.learning.agents.base import TIE_RTOL
from ppl_imitation.learning.domains import Domain, dense_transitions
from tests import reference


def _uniform(key, shape=()) -> np.ndarray:
    return np.asarray(jax.random.uniform(key, shape), dtype=np.float32)


# How near the tie threshold (`best − TIE_RTOL·|best|`) a score below the best must be for
# float32 and float64 to be able to decide its tie either way: about 8 float32 ulps of `best`.
CLOSE_CALL_RTOL = 1e-6


class Decision(NamedTuple):
    """An action, and whether its choice was a close call: some score below the best lies
    within `CLOSE_CALL_RTOL · |best|` of the tie threshold, so that the JAX agent's float32
    scores may count it as tied where these float64 ones do not, or the other way round."""

    action: int
    close_call: bool


def argmax_among_ties(scores: np.ndarray, noise: np.ndarray) -> Decision:
    """The tied-best action (within TIE_RTOL of the best) with the largest noise."""
    best = scores.max()
    threshold = best - TIE_RTOL * abs(best)
    tied = [a for a in range(len(scores)) if scores[a] >= threshold]
    near = (scores < best) & (np.abs(scores - threshold) <= CLOSE_CALL_RTOL * abs(best))
    return Decision(max(tied, key=lambda a: noise[a]), bool(near.any()))


def q_values(probs, reward, succ, values, gamma) -> np.ndarray:
    """Q [S, A]: Σ_j probs[s, a, j] (reward[s, j] + γ values[succ[s, j]])."""
    return (probs * (reward + gamma * values[succ])[:, None, :]).sum(axis=2)


def initial_priority(domain: Domain, model: np.ndarray) -> np.ndarray:
    """[S]: the change of each state's first backup from V = 0, `|max_a Q(s, a)|`."""
    zeros = np.zeros(domain.succ.shape[0])
    return np.abs(q_values(model, domain.reward, domain.succ, zeros, domain.gamma).max(axis=1))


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

    def act(self, key, s: int) -> Decision:
        return argmax_among_ties(self.q[s], _uniform(key, self.q[s].shape))

    def update(self, key, s, a, slot, observer_valid, mentor_transitions) -> None:
        pass


class ReferencePosterior:
    """The counts, and for imitation the mentor's and the weights `w [S, A]` (docs/model.md
    §1.1-1.2).

    The weights are recomputed at a state when its counts change: exactly in NumPy (Eq. 4,
    `gammaln`), or by `posterior.mentor_action_posterior` with the agent's key ("sampled":
    the random draws are the JAX agent's). Rows are drawn by `posterior.sample_dynamics`
    (the draws, again) from float32 copies of the counts and weights.
    """

    def __init__(self, domain: Domain, imitation=False, likelihood="exact", num_samples=10,
                 coupled=True, none_of_the_above=False):  # fmt: skip
        self.domain, self.imitation = domain, imitation
        self.likelihood, self.num_samples, self.coupled = likelihood, num_samples, coupled
        # ⊥ (docs/model.md §1.3): one more candidate, last, with the prior max_a n^{s,a}.
        self.none_prior = domain.prior.max(axis=1) if none_of_the_above else None
        num_states, num_actions, num_slots = domain.prior.shape
        num_choices = num_actions + none_of_the_above
        self.counts = np.zeros_like(domain.prior)
        self.mentor_counts = np.zeros((num_states, num_slots))
        self.weights = np.full((num_states, num_choices), 1 / num_choices)

    def observe(self, key, s, a, slot, observer_valid, mentors):
        """Count; returns the states whose rows may change, `[s]` or `[s, m]`, and whether
        they did (`[True]` or `[True, mentor_valid]`)."""
        if observer_valid:
            self.counts[s, a, slot] += 1
        if not self.imitation or not mentors:
            return [s], [True]
        ((m, m_slot, m_valid),) = mentors  # one mentor
        if m_valid:
            self.mentor_counts[m, m_slot] += 1
        weights = self.mentor_weights(key, [s, m])
        for c, changed in enumerate((observer_valid, m_valid)):
            if changed:
                self.weights[[s, m][c]] = weights[c]
        return [s, m], [True, m_valid]

    def mentor_weights(self, key, states) -> np.ndarray:
        """`w [len(states), A']` at `states` from the current counts (uniform action prior;
        `A' = A + 1` with ⊥, whose candidate row is `Dir(n_⊥)` with no observer counts)."""
        prior = self.domain.prior[states]
        alpha, c_m = prior + self.counts[states], self.mentor_counts[states]
        none_prior = None if self.none_prior is None else self.none_prior[states]
        if self.likelihood == "sampled":
            return np.asarray(
                posterior.mentor_action_posterior(
                    np.float32(prior), np.float32(self.counts[states]), np.float32(c_m),
                    none_prior=None if none_prior is None else np.float32(none_prior),
                    method="sampled", key=key, num_samples=self.num_samples,
                ),
                np.float64,
            )  # fmt: skip
        if none_prior is not None:
            prior = np.concatenate([prior, none_prior[:, None, :]], axis=1)
            alpha = np.concatenate([alpha, none_prior[:, None, :]], axis=1)
        log_l = np.zeros(alpha.shape[:2])
        for i, a in itertools.product(range(alpha.shape[0]), range(alpha.shape[1])):
            support = prior[i, a] > 0
            if np.any(c_m[i][~support] > 0):
                log_l[i, a] = -np.inf
                continue
            x, c = alpha[i, a][support], c_m[i][support]
            log_l[i, a] = (
                np.sum(gammaln(x + c) - gammaln(x)) - gammaln(x.sum() + c.sum()) + gammaln(x.sum())
            )
        weights = np.exp(log_l - log_l.max(axis=1, keepdims=True))
        return weights / weights.sum(axis=1, keepdims=True)

    def mean(self) -> np.ndarray:
        """The posterior mean [S, A, T]: `w Dir-mean(α + c_m) + (1 − w) Dir-mean(α)` (Eq. 3)."""
        prior = self.domain.prior
        alpha = prior + self.counts
        with_mentor = np.where(prior > 0, alpha + self.mentor_counts[:, None, :], 0)
        w = self.weights[:, : prior.shape[1], None]  # ⊥'s weight gives no action the counts
        return w * with_mentor / with_mentor.sum(axis=2, keepdims=True) + (
            1 - w
        ) * alpha / alpha.sum(axis=2, keepdims=True)

    def sample(self, key, s, num_samples) -> np.ndarray:
        """Rows [N, A, T] of `s` drawn from the posterior."""
        return self._draw(key, np.s_[s], num_samples)

    def sample_all(self, key, num_samples) -> np.ndarray:
        """MDPs [N, S, A, T] drawn from the posterior (Gammas at the supported entries)."""
        support = posterior.supported_entries(self.domain.prior)
        return self._draw(key, np.s_[:], num_samples, support=support)

    def _draw(self, key, where, num_samples, support=None):
        arrays = (self.domain.prior, self.counts, self.mentor_counts, self.weights)
        rows = posterior.sample_dynamics(
            key, *(np.float32(x[where]) for x in arrays), num_samples=num_samples,
            coupled=self.coupled, support=support,
        )  # fmt: skip
        return np.asarray(rows, np.float64)


def sweep_after_step(domain, backup, probs, values, priority, states, refresh, ps_backups,
                     ps_threshold):  # fmt: skip
    """Prioritized sweeping after a step: each changed mentor state backed up (no queued
    backups), then the usual sweep from the observer's state `states[0]`."""
    for state, changed in zip(states[1:], refresh[1:], strict=True):
        if changed:
            values, priority, _ = reference.prioritized_sweeping(
                backup, probs, domain.succ, values, priority, state, 0, ps_threshold
            )
    values, priority, _ = reference.prioritized_sweeping(
        backup, probs, domain.succ, values, priority, states[0], ps_backups, ps_threshold
    )
    return values, priority


class ReferenceEpsilonGreedy:
    """ε-greedy on the posterior mean, full sweep or PS (EGBS, EGPS; EGBI with imitation)."""

    def __init__(self, domain: Domain, epsilon, planner, ps_backups=10, ps_threshold=1e-3,
                 posterior=None):  # fmt: skip
        self.domain = domain
        self.epsilon = np.float32(epsilon)  # compared with a float32 draw, as in JAX
        self.planner = planner
        self.ps_backups, self.ps_threshold = ps_backups, ps_threshold
        self.posterior = posterior or ReferencePosterior(domain)
        self.values = np.zeros(domain.succ.shape[0])
        self.priority = initial_priority(domain, self.posterior.mean())

    @property
    def counts(self) -> np.ndarray:
        return self.posterior.counts

    def act(self, key, s: int) -> Decision:
        d = self.domain
        q_s = q_values(self.posterior.mean(), d.reward, d.succ, self.values, d.gamma)[s]
        u = _uniform(key, (len(q_s) + 1,))
        if u[0] < self.epsilon:
            q_s = np.zeros_like(q_s)  # every action ties
        return argmax_among_ties(q_s, u[1:])

    def update(self, key, s, a, slot, observer_valid, mentors) -> None:
        d = self.domain
        states, refresh = self.posterior.observe(key, s, a, slot, observer_valid, mentors)
        model = self.posterior.mean()
        if self.planner == "sweep":
            self.values = q_values(model, d.reward, d.succ, self.values, d.gamma).max(axis=1)
        else:
            backup = reference.greedy_backup(model, d.reward, d.succ, d.gamma)
            self.values, self.priority = sweep_after_step(
                d, backup, model, self.values, self.priority, states, refresh,
                self.ps_backups, self.ps_threshold,
            )  # fmt: skip


def myopic_vpi(q: np.ndarray) -> np.ndarray:
    """VPI [A] from Q samples [M, A] by loops (Dearden et al. 1999; see the JAX docstring)."""
    num_mdps, num_actions = q.shape
    mean = q.mean(axis=0)
    a1, a2 = sorted(range(num_actions), key=lambda a: -mean[a])[:2]  # stable: ties by index
    vpi = np.zeros(num_actions)
    for a in range(num_actions):
        for i in range(num_mdps):
            if a == a1:
                vpi[a] += max(mean[a2] - q[i, a1], 0.0) / num_mdps
            else:
                vpi[a] += max(q[i, a] - mean[a1], 0.0) / num_mdps
    return vpi


class ReferenceBayesianExploration:
    """BE (BEBI with imitation): sampled MDPs, PS in each, argmax E[Q] + VPI; keys as in JAX.

    With `num_mdps = 1` and `hold_sample` it is PSRL (PSBI with imitation): VPI is 0, so the
    action is greedy in the one sample; the sample is held between redraws (no row redraws),
    every draw is solved, and the update key splits in two."""

    def __init__(self, domain: Domain, key_init, posterior, num_mdps, resample_every,
                 redraw_sweeps, ps_backups, ps_threshold, hold_sample=False):  # fmt: skip
        self.domain, self.posterior, self.num_mdps = domain, posterior, num_mdps
        self.resample_every, self.redraw_sweeps = resample_every, redraw_sweeps
        self.ps_backups, self.ps_threshold = ps_backups, ps_threshold
        self.hold_sample = hold_sample
        self.models = posterior.sample_all(key_init, num_mdps)  # [M, S, A, T]
        self.values = np.zeros((num_mdps, domain.succ.shape[0]))
        self.priority = np.array([initial_priority(domain, model) for model in self.models])
        self.step = 0
        if hold_sample:
            self.sweep_values()

    def sweep_values(self) -> None:
        d = self.domain
        for i, model in enumerate(self.models):
            for _ in range(self.redraw_sweeps):
                self.values[i] = reference.bellman_sweep(
                    model, d.reward, d.succ, self.values[i], d.gamma
                )

    @property
    def counts(self) -> np.ndarray:
        return self.posterior.counts

    def act(self, key, s: int) -> Decision:
        d = self.domain
        q = np.array([
            q_values(model[s : s + 1], d.reward[s : s + 1], d.succ[s : s + 1], values, d.gamma)[0]
            for model, values in zip(self.models, self.values, strict=True)
        ])  # fmt: skip
        scores = q.mean(axis=0) + myopic_vpi(q)
        return argmax_among_ties(scores, _uniform(key, scores.shape))

    def update(self, key, s, a, slot, observer_valid, mentors) -> None:
        d = self.domain
        if self.hold_sample:
            key_posterior, key_redraw = jax.random.split(key)
        else:
            key_posterior, key_rows, key_redraw = jax.random.split(key, 3)
        states, refresh = self.posterior.observe(key_posterior, s, a, slot, observer_valid, mentors)
        if not self.hold_sample:
            row_keys = jax.random.split(key_rows, 2)  # the observer's state, then the mentor's
            for c, (state, changed) in enumerate(zip(states, refresh, strict=True)):
                if changed:
                    self.models[:, state] = self.posterior.sample(row_keys[c], state, self.num_mdps)
        for i, model in enumerate(self.models):
            backup = reference.greedy_backup(model, d.reward, d.succ, d.gamma)
            self.values[i], self.priority[i] = sweep_after_step(
                d, backup, model, self.values[i], self.priority[i], states, refresh,
                self.ps_backups, self.ps_threshold,
            )  # fmt: skip
        self.step += 1
        if self.step % self.resample_every == 0:
            self.models = self.posterior.sample_all(key_redraw, self.num_mdps)
            self.sweep_values()


class ReferenceImplicitImitation:
    """EGNBI: ε-greedy, augmented backup with the confidence test, mentor-action estimate."""

    def __init__(self, domain: Domain, epsilon, confidence_z, ps_backups, ps_threshold):
        self.domain = domain
        self.epsilon = np.float32(epsilon)
        self.z, self.ps_backups, self.ps_threshold = confidence_z, ps_backups, ps_threshold
        self.posterior = ReferencePosterior(domain)
        self.mentor_counts = np.zeros(domain.prior.shape[::2])  # [S, T]
        self.values = np.zeros(domain.succ.shape[0])
        self.priority = initial_priority(domain, self.posterior.mean())

    @property
    def counts(self) -> np.ndarray:
        return self.posterior.counts

    def mentor_model(self) -> np.ndarray:
        """P̂_m [S, T]: Dirichlet mean of prior max_a n(s, a) + c_m; 0 where never seen."""
        alpha = self.domain.prior.max(axis=1) + self.mentor_counts
        seen = self.mentor_counts.sum(axis=1, keepdims=True) > 0
        return np.where(seen, alpha / alpha.sum(axis=1, keepdims=True), 0.0)

    def terms(self, values, s):
        """(Q_o(s, ·) [A], Q_m(s), whether the mentor term counts) by loops."""
        d = self.domain
        num_actions, num_slots = d.prior[s].shape
        x = np.array([d.reward[s, j] + d.gamma * values[d.succ[s, j]] for j in range(num_slots)])

        def moments(alpha):
            m = alpha / alpha.sum()
            mean = sum(m[j] * x[j] for j in range(len(x)))
            second = sum(m[j] * x[j] ** 2 for j in range(len(x)))
            return mean, max(second - mean**2, 0.0) / (alpha.sum() + 1)

        alpha_o = d.prior[s] + self.counts[s]
        q_o, var_o = np.array([moments(alpha_o[a]) for a in range(num_actions)]).T
        q_m, var_m = moments(d.prior[s].max(axis=0) + self.mentor_counts[s])
        lower_o = max(q - self.z * np.sqrt(v) for q, v in zip(q_o, var_o, strict=True))
        counts = self.mentor_counts[s].sum() > 0 and q_m + self.z * np.sqrt(var_m) >= lower_o
        return np.array(q_o), q_m, counts

    def backup(self, values, s):
        q_o, q_m, counts = self.terms(values, s)
        return max(q_o.max(), q_m) if counts else q_o.max()

    def act(self, key, s: int) -> Decision:
        q_o, q_m, counts = self.terms(self.values, s)
        scores = q_o
        if counts and q_m > q_o.max():
            observer_rows = self.posterior.mean()[s]
            scores = -np.abs(observer_rows - self.mentor_model()[s]).sum(axis=1)
        u = _uniform(key, (len(scores) + 1,))
        if u[0] < self.epsilon:
            scores = np.zeros_like(scores)
        return argmax_among_ties(scores, u[1:])

    def update(self, key, s, a, slot, observer_valid, mentors) -> None:
        states, refresh = self.posterior.observe(key, s, a, slot, observer_valid, mentors)
        if mentors:
            ((m, m_slot, m_valid),) = mentors
            if m_valid:
                self.mentor_counts[m, m_slot] += 1
            states, refresh = [s, m], [True, m_valid]
        probs = np.concatenate([self.posterior.mean(), self.mentor_model()[:, None]], axis=1)
        self.values, self.priority = sweep_after_step(
            self.domain, self.backup, probs, self.values, self.priority, states, refresh,
            self.ps_backups, self.ps_threshold,
        )  # fmt: skip


def _reference_posterior(dynamics: DynamicsPosterior, learner: Domain) -> ReferencePosterior:
    if dynamics.num_mentors > 1:
        raise ValueError(f"no reference for {dynamics.num_mentors} mentors")
    return ReferencePosterior(
        learner,
        imitation=dynamics.num_mentors > 0,
        likelihood=dynamics.mentor_likelihood,
        num_samples=dynamics.num_likelihood_samples,
        coupled=dynamics.coupled,
        none_of_the_above=dynamics.none_of_the_above,
    )


def reference_agent(agent, learner: Domain, key_init):
    """The reference of a JAX agent of `ppl_imitation.learning.agents`, with its settings.

    `key_init` is the key the harness gives `agent.init`.
    """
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
            posterior=_reference_posterior(agent.posterior, learner),
        )
    if isinstance(agent, BayesianExploration | PosteriorSampling):
        held = isinstance(agent, PosteriorSampling)
        return ReferenceBayesianExploration(
            learner,
            key_init,
            _reference_posterior(agent.posterior, learner),
            num_mdps=1 if held else agent.num_mdps,
            resample_every=int(agent.resample_every),
            redraw_sweeps=agent.redraw_sweeps,
            ps_backups=agent.planner.num_backups,
            ps_threshold=float(agent.planner.threshold),
            hold_sample=held,
        )
    if isinstance(agent, ImplicitImitation):
        return ReferenceImplicitImitation(
            learner,
            float(agent.epsilon),
            float(agent.confidence_z),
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
    """What a reference run saw, per step [N]: states, actions, whether each action was a
    close call (`Decision`), slots, rewards, each mentor's states [N, J]; and the agent at the
    end (with its `values`)."""

    s: np.ndarray
    a: np.ndarray
    close_call: np.ndarray
    slot: np.ndarray
    r: np.ndarray
    mentor_s: np.ndarray
    agent: object


def run_reference(key, agent, learner: Domain, mentor, *, num_steps: int) -> ReferenceRun:
    """One run of the JAX `agent`'s reference beside the mentors, keyed as `harness.run`."""
    mentor_domains = [mentor] if isinstance(mentor, Domain) else list(mentor or [])
    key_env, key_mentor, key_agent = jax.random.split(key, 3)
    u = _uniform(key_env, (num_steps,))
    key_init, key_act, key_update = jax.random.split(key_agent, 3)
    act_keys = jax.random.split(key_act, num_steps)
    update_keys = jax.random.split(key_update, num_steps)
    mentor_act_keys, mentor_u = [], []
    for k in jax.random.split(key_mentor, len(mentor_domains)):
        _, key_mentor_act, key_mentor_env = jax.random.split(k, 3)
        mentor_act_keys.append(jax.random.split(key_mentor_act, num_steps))
        mentor_u.append(_uniform(key_mentor_env, (num_steps,)))
    learner_agent = reference_agent(agent, learner, key_init)
    mentors = [ReferenceOracle(m) for m in mentor_domains]
    s, mentor_s = learner.start, [m.start for m in mentor_domains]
    trace = {"s": [], "a": [], "close_call": [], "slot": [], "r": [], "mentor_s": []}
    for i in range(num_steps):
        a, close_call = learner_agent.act(act_keys[i], s)
        slot = step_environment(u[i], learner, s, a)
        mentor_transitions = []  # (s, slot in the learner's succ, valid) of each mentor
        for j, (m, domain) in enumerate(zip(mentors, mentor_domains, strict=True)):
            m_a = m.act(mentor_act_keys[j][i], mentor_s[j]).action
            m_t = domain.succ[
                mentor_s[j], step_environment(mentor_u[j][i], domain, mentor_s[j], m_a)
            ]
            valid = not (domain.reset[mentor_s[j]] or learner.reset[mentor_s[j]])
            learner_slot = list(learner.succ[mentor_s[j]]).index(m_t) if valid else 0
            mentor_transitions.append((mentor_s[j], learner_slot, valid))
            trace["mentor_s"].append(mentor_s[j])
            mentor_s[j] = int(m_t)
        learner_agent.update(update_keys[i], s, a, slot, not learner.reset[s], mentor_transitions)
        step = {
            "s": s,
            "a": a,
            "close_call": close_call,
            "slot": slot,
            "r": learner.reward[s, slot],
        }
        for name, value in step.items():
            trace[name].append(value)
        s = int(learner.succ[s, slot])
    return ReferenceRun(
        s=np.array(trace["s"]),
        a=np.array(trace["a"]),
        close_call=np.array(trace["close_call"], dtype=bool),
        slot=np.array(trace["slot"]),
        r=np.array(trace["r"]),
        mentor_s=np.array(trace["mentor_s"], dtype=int).reshape(num_steps, len(mentors)),
        agent=learner_agent,
    )
