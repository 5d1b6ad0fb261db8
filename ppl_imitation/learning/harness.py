"""The experiment harness: one learning run is a pure function of a key; runs are vmapped.

A run of `num_steps` steps of an agent in the learner domain, beside `J` mentors (Oracles
for their own domains, each in its own copy, one step per learner step from step 0). At
step `i`, with the learner in `s_i` and mentor `j` in `m_i^j`:

1. the agent picks `a_i = act(key_act_i, state, knowledge, s_i)`;
2. the environment draws slot `j_i` from `probs[s_i, a_i]` by the inverse CDF of a uniform
   `u_i`: `s_{i+1} = succ[s_i, j_i]`, `r_i = reward[s_i, j_i]` (`environment.transition`);
3. each mentor acts greedily and steps the same way in its own domain;
4. the agent sees `Observation` (its transition unless `s_i` is a reset state, the mentors'
   unless they left a reset state of their domain or of the learner's) and updates with
   `update(key_update_i, state, knowledge, obs)`.

Keys: the run key splits into `key_env, key_mentor, key_agent`, so that runs of different
agents with the same key see the same environment draws and the same mentor trajectories
(paired seeds). The learner's draws are `u = uniform(key_env, [N])`. `key_agent` splits into
`key_init, key_act, key_update`, and `key_act`, `key_update` into one key per step.
`key_mentor` splits into one key per mentor, each into `key_init, key_act, key_env`, used
the same way. The draws are made before the scan, in bulk.
"""

import functools
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ppl_imitation.learning.agents import Agent, Observation
from ppl_imitation.learning.domains import Domain
from ppl_imitation.learning.environment import EnvState, transition
from ppl_imitation.learning.world import (
    World,
    make_world,
    split_run_key,
    start_mentors,
    step_mentors,
)


class Carry(NamedTuple):
    """The scan carry of a run.

    Fields:
        s: int32 [] the learner's state.
        agent_state: the agent's state.
        mentor_s: int32 [J] the mentors' states.
        mentor_state: the mentors' Oracle states [J, ...] (None without mentors).
    """

    s: jax.Array
    agent_state: tuple
    mentor_s: jax.Array
    mentor_state: tuple | None


class Trajectory(NamedTuple):
    """What a run records, on a leading step axis [N, ...].

    Fields:
        obs: the `Observation` of each step.
        r: [N] the learner's reward at each step.
    """

    obs: Observation
    r: jax.Array


class StepInputs(NamedTuple):
    """The per-step randomness of a run, drawn before the scan [N, ...] (see the module docstring).

    Fields:
        key_act, key_update: the agent's keys of each step.
        u: [N] the learner's environment uniforms.
        mentor: `(key_act [N, J], u [N, J])` of the mentors (None without mentors).
    """

    key_act: jax.Array
    key_update: jax.Array
    u: jax.Array
    mentor: tuple | None


def run_keys(key: jax.Array, num_runs: int) -> jax.Array:
    """The keys of `num_runs` runs, [num_runs]: run `i` of every `run_many(key, ...)` is keyed
    `run_keys(key, num_runs)[i]` (paired seeds across agents)."""
    return jax.random.split(key, num_runs)


def _start(key: jax.Array, agent: Agent, world: World, num_steps: int):
    """The initial `Carry` of a run and its `StepInputs` (all of its draws, in bulk)."""
    knowledge = world.knowledge
    u, key_mentor, key_agent = split_run_key(world, key, num_steps)
    key_init, key_act, key_update = jax.random.split(key_agent, 3)
    mentor_state, mentor_xs = start_mentors(world, key_mentor, num_steps)
    carry = Carry(
        s=knowledge.start,
        agent_state=agent.init(key_init, knowledge),
        mentor_s=jnp.zeros((0,), jnp.int32)
        if mentor_state is None
        else world.mentors.knowledge.start,
        mentor_state=mentor_state,
    )
    inputs = StepInputs(
        jax.random.split(key_act, num_steps), jax.random.split(key_update, num_steps), u, mentor_xs
    )
    return carry, inputs


def _scan(agent: Agent, world: World, carry: Carry, inputs: StepInputs, steps: jax.Array):
    """The steps of `inputs` from `carry` (pure): the final carry and the `Trajectory`.

    `steps`, int32 [n], are the steps' indices in the run (`Observation.step`).
    """
    knowledge = world.knowledge

    def step(carry: Carry, xs: tuple[StepInputs, jax.Array]):
        xs, i = xs
        s = carry.s
        a = agent.act(xs.key_act, carry.agent_state, knowledge, s)
        t, _, r, _, info = transition(xs.u, EnvState(s), a, world.environment)
        slot = info["slot"]
        mentor_t, mentor_slot, mentor_valid = step_mentors(
            world, xs.mentor, carry.mentor_state, carry.mentor_s
        )
        obs = Observation(
            s=s,
            a=a,
            t=t,
            slot=slot,
            observer_valid=~knowledge.reset[s],
            mentor_s=carry.mentor_s,
            mentor_t=mentor_t,
            mentor_slot=mentor_slot,
            mentor_valid=mentor_valid,
            step=i,
        )
        agent_state = agent.update(xs.key_update, carry.agent_state, knowledge, obs)
        carry = carry._replace(s=t, agent_state=agent_state, mentor_s=mentor_t)
        return carry, Trajectory(obs=obs, r=r)

    return jax.lax.scan(step, carry, (inputs, steps))


def _rollout(key: jax.Array, agent: Agent, world: World, num_steps: int):
    """One run (pure; see the module docstring). Returns the final carry and a Trajectory."""
    carry, inputs = _start(key, agent, world, num_steps)
    return _scan(agent, world, carry, inputs, jnp.arange(num_steps, dtype=jnp.int32))


@functools.partial(jax.jit, static_argnames="num_steps")
def _rollout_jit(key, agent, world, num_steps):
    return _rollout(key, agent, world, num_steps)


_RUNS, _SAME = jax.sharding.PartitionSpec("runs"), jax.sharding.PartitionSpec()


def _mesh(devices) -> jax.sharding.Mesh:
    return jax.sharding.Mesh(np.array(devices), ("runs",))


def _per_device(mesh, function, in_specs):
    """`function` run by each device of `mesh` on its own block of the runs (`jax.shard_map`),
    its outputs split along runs. No device waits on another: a while loop over one device's
    runs ends when they are done. (`check_vma=False`: its check rejects a while loop whose carry
    starts as a constant and becomes per-run; nothing here is reduced across devices.)"""
    return jax.shard_map(function, mesh=mesh, in_specs=in_specs, out_specs=_RUNS, check_vma=False)


@functools.partial(jax.jit, static_argnames=("num_steps", "mesh"))
def _start_many(keys, agent, world, num_steps, mesh):
    def start(keys, agent, world):
        return jax.vmap(lambda key: _start(key, agent, world, num_steps))(keys)

    return _per_device(mesh, start, (_RUNS, _SAME, _SAME))(keys, agent, world)


@jax.jit
def _internals(agent, carry):
    return jax.vmap(agent.internals)(carry.agent_state)


@functools.partial(jax.jit, donate_argnums=2, static_argnames="mesh")
def _scan_many(agent, world, carry, inputs, steps, mesh):
    """One chunk of steps of every run: inputs [R, chunk, ...] -> carries, rewards [R, chunk].

    `steps [chunk]` are not batched over runs, so that schedules on them stay branches.
    """

    def scan(carry, inputs, agent, world, steps):
        carry, trajectory = jax.vmap(lambda c, x: _scan(agent, world, c, x, steps))(carry, inputs)
        return carry, trajectory.r

    in_specs = (_RUNS, _RUNS, _SAME, _SAME, _SAME)
    return _per_device(mesh, scan, in_specs)(carry, inputs, agent, world, steps)


def rollout(
    key: jax.Array,
    agent: Agent,
    learner: Domain,
    mentor: Domain | Sequence[Domain] | None,
    num_steps: int,
) -> tuple[Carry, Trajectory]:
    """One run, with everything it saw: the final `Carry` and the `Trajectory` [N, ...]."""
    return _rollout_jit(key, agent, make_world(learner, mentor), num_steps=num_steps)


def run(
    key: jax.Array,
    agent: Agent,
    learner: Domain,
    mentor: Domain | Sequence[Domain] | None,
    num_steps: int,
) -> jax.Array:
    """The learner's reward at each step of one run, [num_steps]."""
    return rollout(key, agent, learner, mentor, num_steps)[1].r


# Steps per chunk of `run_many` by default: short enough that a chunk of the slowest agent at
# 50 runs returns to Python within about a second on a 2-core CPU (progress and Ctrl-C).
CHUNK_STEPS = 100


def run_many(
    key: jax.Array,
    agent: Agent,
    learner: Domain,
    mentor: Domain | Sequence[Domain] | None,
    *,
    num_runs: int,
    num_steps: int,
    runs: range | None = None,
    shard: bool = True,
    chunk_steps: int | None = None,
    on_chunk: Callable[[int, Callable[[], dict]], None] | None = None,
) -> np.ndarray:
    """Rewards [len(runs), num_steps] of runs, run `i` keyed `run_keys(key, num_runs)[i]`.

    Agents given the same `key` are compared on paired seeds. A run depends on its key alone:
    the result is the same whatever `chunk_steps`, and whatever `runs` and `shard` in
    distribution; bit for bit only where each device holds as many runs, since XLA's CPU code
    can round a run's sums differently beside another number of runs (docs/protocol.md §4.9).

    Args:
        runs: the run indices to compute, a range within `[0, num_runs)` (default: all), so
            that slices of the runs computed apart concatenate to the full result.
        shard: split the runs over all local devices (`jax.local_devices()`: the GPUs, or the
            CPU's host devices, see `docs/protocol.md`); False: one device.
        chunk_steps: steps per compiled call (default `CHUNK_STEPS`); the scan returns to
            Python between chunks, where `on_chunk(steps_done, internals)` is called and a
            KeyboardInterrupt stops the run. `internals()` gives the agent's record of its
            state (`agent.internals`) in every run after `steps_done` steps, NumPy arrays
            [len(runs), ...]: the opt-in way to see inside the agents of a run.

    The compiled programs are cached per agent structure, domain shapes, number of runs and
    chunk length (not per ε or domain values).
    """
    runs, chunks, mesh, world, carry, inputs = _started(
        key,
        agent,
        learner,
        mentor,
        num_runs=num_runs,
        num_steps=num_steps,
        runs=runs,
        shard=shard,
        chunk_steps=chunk_steps,
    )

    def internals() -> dict[str, np.ndarray]:
        return {k: np.asarray(v)[: len(runs)] for k, v in _internals(agent, carry).items()}

    rewards = []
    for steps in chunks:
        chunk = jax.tree.map(lambda x, steps=steps: x[:, steps], inputs)
        indices = jnp.arange(steps.start, steps.stop, dtype=jnp.int32)
        carry, r = _wait(_scan_many(agent, world, carry, chunk, indices, mesh))
        rewards.append(np.asarray(r))
        if on_chunk is not None:
            on_chunk(steps.stop, internals)
    return np.concatenate(rewards, axis=1)[: len(runs)]


def compile_ahead(
    key: jax.Array,
    agent: Agent,
    learner: Domain,
    mentor: Domain | Sequence[Domain] | None,
    **options,
) -> None:
    """Compile the programs that `run_many(key, agent, learner, mentor, **options)` runs
    (`options`: its keyword arguments but `on_chunk`), without running a step (the runs'
    start is computed): a later `run_many` with the same arguments in this process then traces
    and compiles nothing. Compile holds one core, so a caller can compile the next agents in
    threads while one runs (`reproduce`)."""
    _, chunks, mesh, world, carry, inputs = _started(key, agent, learner, mentor, **options)
    for steps in {s.stop - s.start: s for s in chunks}.values():  # one program per length
        chunk = jax.tree.map(lambda x, steps=steps: x[:, steps], inputs)
        indices = jnp.arange(steps.start, steps.stop, dtype=jnp.int32)
        _scan_many.lower(agent, world, carry, chunk, indices, mesh).compile()


def _started(
    key, agent, learner, mentor, *, num_runs, num_steps, runs=None, shard=True, chunk_steps=None
):
    """`run_many`'s arguments checked, and its runs started: `(runs, chunks, mesh, world,
    carry, inputs)`, `chunks` the slices of steps of each compiled call."""
    runs = range(num_runs) if runs is None else runs
    for name, value in (("num_runs", num_runs), ("num_steps", num_steps)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{name}: expected a positive integer, got {value!r}")
    if not isinstance(runs, range) or runs.step != 1 or not 0 <= runs.start < runs.stop <= num_runs:
        raise ValueError(f"runs: expected a non-empty range within [0, {num_runs}), got {runs!r}")
    chunk_steps = min(CHUNK_STEPS if chunk_steps is None else chunk_steps, num_steps)
    if chunk_steps < 1:
        raise ValueError(f"chunk_steps: expected a positive integer, got {chunk_steps}")
    # Every chunk but a shorter last one has one length: one compiled program.
    chunks = [
        slice(start, min(start + chunk_steps, num_steps))
        for start in range(0, num_steps, chunk_steps)
    ]
    keys = run_keys(key, num_runs)[runs.start : runs.stop]
    devices = jax.local_devices() if shard else jax.local_devices()[:1]
    # Pad the runs to a multiple of the devices with copies of the first (dropped at the end).
    padding = -len(runs) % len(devices)
    keys = jnp.concatenate([keys, jnp.repeat(keys[:1], padding, axis=0)])
    mesh = _mesh(devices)
    keys = jax.device_put(keys, jax.sharding.NamedSharding(mesh, _RUNS))
    world = make_world(learner, mentor)
    carry, inputs = _wait(_start_many(keys, agent, world, num_steps, mesh))
    return runs, chunks, mesh, world, carry, inputs


def _wait(tree):
    """`tree` once every array in it is computed, waiting in short sleeps (so that Ctrl-C,
    which Python handles between them, interrupts a long compiled call within 0.1 s)."""
    for leaf in jax.tree.leaves(tree):
        if jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key):
            leaf = jax.random.key_data(leaf)
        while not leaf.is_ready():
            time.sleep(0.01)
    return tree


def estimate_bytes(
    agent: Agent,
    learner: Domain,
    mentor: Domain | Sequence[Domain] | None,
    *,
    num_runs: int,
    num_steps: int,
) -> int:
    """Approximate peak memory of `run_many` in bytes, from shapes alone (nothing allocated).

    Counts the carries of all runs three times (the carry, a chunk's output and XLA's working
    copies of the largest state arrays), the step inputs and the rewards.
    """
    world = make_world(learner, mentor)
    carry, inputs = jax.eval_shape(
        lambda: _start_many(
            run_keys(jax.random.key(0), num_runs),
            agent,
            world,
            num_steps,
            _mesh(jax.local_devices()[:1]),
        )
    )

    def size(tree):
        return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(tree))

    return 3 * size(carry) + size(inputs) + 4 * num_runs * num_steps
