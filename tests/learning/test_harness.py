"""The harness: determinism and pairing, chunks, slices and shards, mentors, windows, the
Oracle's figure."""

import functools
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from ppl_imitation.learning import agents, domains, harness, planning
from ppl_imitation.study import results


@pytest.fixture(scope="module")
def chain():
    return domains.make_domain("chain")


# One compiled program for the EGPS-on-chain tests (ε is data, not part of the program).
CHAIN_RUNS, CHAIN_STEPS = 20, 1500


def test_same_seed_is_bit_identical_and_runs_differ(chain):
    agent = agents.make_agent("EGPS", chain)
    key = jax.random.key(7)
    first = harness.run_many(key, agent, chain, chain, num_runs=CHAIN_RUNS, num_steps=CHAIN_STEPS)
    second = harness.run_many(key, agent, chain, chain, num_runs=CHAIN_RUNS, num_steps=CHAIN_STEPS)
    assert first.shape == (CHAIN_RUNS, CHAIN_STEPS)
    np.testing.assert_array_equal(first, second)
    assert len({row.tobytes() for row in first}) == CHAIN_RUNS  # every run is its own
    other = harness.run_many(
        jax.random.key(8), agent, chain, chain, num_runs=CHAIN_RUNS, num_steps=CHAIN_STEPS
    )
    assert not np.array_equal(first, other)


def test_run_many_row_is_the_single_run_of_its_key(chain):
    agent = agents.make_agent("EGBS", chain)
    key = jax.random.key(3)
    rewards = harness.run_many(key, agent, chain, chain, num_runs=4, num_steps=200)
    for i, run_key in enumerate(jax.random.split(key, 4)):
        np.testing.assert_array_equal(rewards[i], harness.run(run_key, agent, chain, chain, 200))


def test_paired_seeds_give_every_agent_the_same_mentor_and_draws():
    learner = domains.make_domain("flagworld-moved-goal")
    mentor = domains.make_domain(domains.mentor_domain(learner.name))
    key = jax.random.key(11)
    trajectories = [
        harness.rollout(key, agents.make_agent(name, learner), learner, mentor, 300)[1]
        for name in agents.AGENT_NAMES
    ]
    for trajectory in trajectories[1:]:
        for field in ("mentor_s", "mentor_t", "mentor_slot", "mentor_valid"):
            np.testing.assert_array_equal(
                getattr(trajectory.obs, field), getattr(trajectories[0].obs, field)
            )
    # The learners themselves behave differently (the Oracle knows its goal).
    assert not np.array_equal(trajectories[0].obs.s, trajectories[1].obs.s)


def test_observations_exclude_episode_resets_and_map_mentor_slots():
    learner = domains.make_domain("flagworld-moved-goal")
    mentor = domains.make_domain("flagworld")
    agent = agents.make_agent("Oracle", learner)
    _, trajectory = harness.rollout(jax.random.key(5), agent, learner, mentor, 300)
    obs = jax.tree.map(np.asarray, trajectory.obs)
    np.testing.assert_array_equal(obs.observer_valid, ~learner.reset[obs.s])
    np.testing.assert_array_equal(obs.t, learner.succ[obs.s, obs.slot])
    assert (obs.t[~obs.observer_valid] == learner.start).all()
    fields = (obs.mentor_s, obs.mentor_t, obs.mentor_slot, obs.mentor_valid)
    m_s, m_t, m_slot, m_valid = (x[:, 0] for x in fields)  # the one mentor's
    # Invalid exactly where the mentor leaves its goal (G1) or the learner's goal (G2).
    np.testing.assert_array_equal(m_valid, ~(mentor.reset[m_s] | learner.reset[m_s]))
    assert mentor.reset[m_s].any() and learner.reset[m_s].any()
    np.testing.assert_array_equal(learner.succ[m_s, m_slot][m_valid], m_t[m_valid])
    assert (mentor.probs[m_s, :, :].max(axis=1)[m_valid, m_slot[m_valid]] > 0).all()
    # The mentor moves on: its next state is this step's successor.
    np.testing.assert_array_equal(m_s[1:], m_t[:-1])


def test_any_number_of_mentors(chain):
    agent = agents.make_agent("Oracle", chain)
    key = jax.random.key(2)
    alone = harness.rollout(key, agent, chain, None, 100)[1]
    pair = harness.rollout(key, agent, chain, [chain, chain], 100)[1]
    assert alone.obs.mentor_s.shape == (100, 0) and pair.obs.mentor_s.shape == (100, 2)
    assert not np.array_equal(pair.obs.mentor_s[:, 0], pair.obs.mentor_s[:, 1])
    np.testing.assert_array_equal(alone.r, pair.r)  # the learner's run ignores its mentors


def test_one_compiled_program_serves_every_epsilon_and_same_shaped_domain():
    flagworld = domains.make_domain("flagworld")
    moved = domains.make_domain("flagworld-moved-goal")
    key = jax.random.key(0)
    harness.run_many(
        key, agents.make_agent("EGBS", flagworld), flagworld, flagworld, num_runs=2, num_steps=50
    )
    before = harness._scan_many._cache_size()
    for epsilon in (0.01, 0.2):
        agent = agents.make_agent("EGBS", moved, epsilon=epsilon)
        harness.run_many(key, agent, moved, flagworld, num_runs=2, num_steps=50)
    assert harness._scan_many._cache_size() == before


def test_compile_ahead_leaves_run_many_nothing_to_compile():
    # compile_ahead compiles the programs run_many calls (a start, and one chunk program per
    # chunk length: 7 and 2 here), so that run_many then traces and compiles nothing.
    chain = domains.make_domain("chain")
    agent = agents.make_agent("EGPS", chain, epsilon=0.3)
    key, shape = jax.random.key(3), dict(num_runs=3, num_steps=30, chunk_steps=7)
    events, recording = [], [False]

    def record(event, *_, **__):
        if recording[0]:
            events.append(event)

    jax.monitoring.register_event_listener(record)
    jax.monitoring.register_event_duration_secs_listener(record)
    harness.compile_ahead(key, agent, chain, chain, **shape)
    recording[0] = True
    try:
        rewards = harness.run_many(key, agent, chain, chain, **shape)
    finally:
        recording[0] = False
    assert not [e for e in events if e.startswith("/jax/core/compile/")], events
    expected = harness.run_many(key, agent, chain, chain, num_runs=3, num_steps=30)
    np.testing.assert_array_equal(rewards, expected)


def test_oracle_reaches_the_exact_long_run_reward_on_flagworld():
    flagworld = domains.make_domain("flagworld")
    agent = agents.make_agent("Oracle", flagworld)
    num_runs, num_steps, burn_in = 50, 3000, 1000
    rewards = harness.run_many(
        jax.random.key(4), agent, flagworld, flagworld, num_runs=num_runs, num_steps=num_steps
    )
    # The Oracle's curve climbs from 0 over the first 200 steps.
    curve = results.windowed(rewards).mean(axis=0)
    assert curve[0] < 0.1 * curve[-1] and curve[199] > 0.8 * curve[-1]
    # Reward per 200 steps after the burn-in, one estimate per run; tolerance from their SE.
    per_run = rewards[:, burn_in:].sum(axis=1) * 200 / (num_steps - burn_in)
    se = per_run.std(ddof=1) / np.sqrt(num_runs)
    q = np.asarray(jax.jit(agent.init)(jax.random.key(0), agents.make_knowledge(flagworld)).q)
    exact = 200 * planning.average_reward_per_step(flagworld, q.argmax(axis=1))
    assert abs(exact - 18.25) < 0.05
    assert abs(per_run.mean() - exact) < 4 * se, (per_run.mean(), exact, se)


def test_egps_learns_chain_better_than_acting_at_random(chain):
    key = jax.random.key(9)
    final = {
        epsilon: results.windowed(
            harness.run_many(
                key,
                agents.make_agent("EGPS", chain, epsilon=epsilon),
                chain,
                chain,
                num_runs=CHAIN_RUNS,
                num_steps=CHAIN_STEPS,
            )
        )[:, -1]
        for epsilon in (0.1, 1.0)
    }
    gain = final[0.1] - final[1.0]  # paired seeds
    assert gain.mean() > 4 * gain.std(ddof=1) / np.sqrt(CHAIN_RUNS)


def test_bad_run_sizes_are_rejected(chain):
    agent = agents.make_agent("Oracle", chain)
    key = jax.random.key(0)
    for sizes, match in [
        (dict(num_runs=0, num_steps=10), "num_runs: expected a positive integer"),
        (dict(num_runs=2, num_steps=2.5), "num_steps: expected a positive integer"),
        (dict(num_runs=4, num_steps=10, runs=range(3, 5)), "runs: expected a non-empty range"),
        (dict(num_runs=4, num_steps=10, runs=range(2, 2)), "runs: expected a non-empty range"),
        (dict(num_runs=4, num_steps=10, chunk_steps=0), "chunk_steps: expected a positive"),
    ]:
        with pytest.raises(ValueError, match=match):
            harness.run_many(key, agent, chain, chain, **sizes)


def test_chunks_and_run_slices_leave_the_runs_unchanged():
    # BEBI: the agent with the most state (sampled MDPs, weights, full redraws). Each BEBI
    # program takes a while to compile, so the test needs few: 4 runs in chunks, single runs
    # of one length, a slice of 2 runs in one chunk.
    chain = domains.make_domain("chain")
    agent = agents.make_agent("BEBI", chain, resample_every=40)
    key, num_runs, num_steps = jax.random.key(5), 4, 130
    done, internals = [], []

    def on_chunk(steps_done, record):
        done.append(steps_done)
        internals.append(record())

    run_many = functools.partial(
        harness.run_many, key, agent, chain, chain, num_runs=num_runs, num_steps=num_steps
    )
    chunked = run_many(chunk_steps=50, on_chunk=on_chunk)  # 3 chunks, the last shorter
    assert done == [50, 100, 130]
    rollouts = [
        harness.rollout(run_key, agent, chain, chain, num_steps)
        for run_key in harness.run_keys(key, num_runs)
    ]
    np.testing.assert_array_equal(chunked, np.stack([t.r for _, t in rollouts]))
    # The record after each chunk is the agent's state after that many steps: its observer
    # counts are those of the run's own first transitions, and after the last chunk it is
    # the rollout's final record.
    carry, trajectory = rollouts[2]
    obs = jax.tree.map(np.asarray, trajectory.obs)
    for steps_done, record in zip(done, internals, strict=True):
        counts = np.zeros(chain.prior.shape)
        seen = slice(0, steps_done)
        np.add.at(counts, (obs.s[seen], obs.a[seen], obs.slot[seen]), obs.observer_valid[seen])
        np.testing.assert_array_equal(record["observer_counts"][2], counts)
    expected = agent.internals(carry.agent_state)
    assert (
        internals[-1].keys()
        == expected.keys()
        == {"observer_counts", "mentor_counts", "weights", "values"}
    )
    for name, value in expected.items():
        np.testing.assert_array_equal(internals[-1][name][2], value, err_msg=name)
    part = run_many(runs=range(1, 3), chunk_steps=num_steps)
    np.testing.assert_array_equal(part, chunked[1:3])


SHARDED = """
import jax, numpy as np
from ppl_imitation.learning import agents, domains, harness
assert len(jax.local_devices()) == 2, jax.local_devices()
chain = domains.make_domain("chain")
agent = agents.make_agent("BE", chain)
args = (jax.random.key(1), agent, chain, chain)
sharded = harness.run_many(*args, num_runs=5, num_steps=300, shard=True)  # 5 runs: padded to 6
single = harness.run_many(*args, num_runs=5, num_steps=300, shard=False)
np.testing.assert_array_equal(sharded, single)
print("equal", sharded.sum())
"""


def test_runs_sharded_over_two_host_devices_equal_the_unsharded_runs():
    # Each run is computed whole on one device (runs are independent), so XLA gives the same
    # bits; two host devices need the flag before JAX starts, hence a subprocess.
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    env = dict(os.environ, XLA_FLAGS=flags.strip())
    done = subprocess.run(
        [sys.executable, "-c", SHARDED], env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("equal")
