"""Benchmark: every agent of an experiment, as `ppl-imitation reproduce` builds and runs it.

Prints, per agent: the first call (compile included, empty compile cache), the compile time
(first call minus a second, run-only call), run-steps/s, the CPU time per run-step of the
run-only call (what one core spends on one run's step), how many cores were busy (CPU time
over wall time of the first call), the devices the runs were sharded over and the peak
resident memory. Each agent runs in a fresh process, so that its compile cache and peak
memory are its own.

    .venv/bin/python -m benchmarks.bench_agents                     # flagworld, 50 x 5000
    .venv/bin/python -m benchmarks.bench_agents --experiment tutoring --agents BEBI
    .venv/bin/python -m benchmarks.bench_agents --devices 1         # no sharding

Where the time goes (`--profile AGENT`): the agent's run time with one part of its step
switched off or made cheaper through its public settings (no prioritized-sweeping backups, no
full redraws, exact instead of sampled mentor weights, one sampled MDP instead of five); the
difference to the default is the cost of that part.

    .venv/bin/python -m benchmarks.bench_agents --profile BEBI --runs 50 --steps 2000
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PROFILE_VARIANTS = {
    "default": {},
    "no backups (ps_backups=0)": {"ps_backups": 0},
    "no full redraws (resample_every=10**9)": {"resample_every": 10**9},
    "exact mentor weights": {"mentor_likelihood": "exact"},
    "one sampled MDP (num_mdps=1)": {"num_mdps": 1},
}


def _cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _measure(experiment_name: str, agent_name: str, runs: int, steps: int, overrides: dict):
    """In a fresh process: the first call (compile + run), then a second; print one JSON line."""
    import jax
    import numpy as np

    from ppl_imitation.learning import harness
    from ppl_imitation.study.experiments import evaluation_key, get_experiment, resolve

    experiment = get_experiment(experiment_name)
    agent, learner, mentor = resolve(experiment, agent_name, overrides).build()
    key = evaluation_key(0)

    def call():
        cpu, start = _cpu_seconds(), time.perf_counter()
        rewards = harness.run_many(key, agent, learner, mentor, num_runs=runs, num_steps=steps)
        return rewards, time.perf_counter() - start, _cpu_seconds() - cpu

    first, first_s, first_cpu = call()
    _, run_s, run_cpu = call()
    print(
        json.dumps(
            {
                "agent": agent_name,
                "first_call_s": first_s,
                "compile_s": max(first_s - run_s, 0.0),
                "run_s": run_s,
                "steps_per_s": runs * steps / run_s,
                "cores_busy": first_cpu / first_s,
                "run_cores_busy": run_cpu / run_s,
                "devices": len(jax.local_devices()),
                "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                "mean_reward": float(np.mean(first)),
            }
        )
    )


def _child(args, name: str, overrides: dict) -> dict:
    """Measure one agent (with settings `overrides`) in a fresh process."""
    command = [
        sys.executable, "-m", "benchmarks.bench_agents", "--child",
        "--experiment", args.experiment, "--agents", name,
        "--runs", str(args.runs), "--steps", str(args.steps),
        "--devices", str(args.devices), "--overrides", json.dumps(overrides),
    ]  # fmt: skip
    env = dict(os.environ, PPL_IMITATION_CACHE="")  # an empty compile cache
    out = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, env=env)
    if out.returncode != 0:
        sys.exit(f"benchmark of {name} {overrides} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _table(args) -> None:
    from ppl_imitation.study.experiments import get_experiment

    names = args.agents or list(get_experiment(args.experiment).agents)
    print(
        f"{args.experiment}: {args.runs} runs x {args.steps} steps per agent, "
        f"{args.devices} device(s), {os.cpu_count()} cores"
    )
    print(
        f"{'agent':<8}{'first call s':>13}{'compile s':>10}{'run s':>8}{'run-steps/s':>13}"
        f"{'core µs/run-step':>17}{'cores busy':>11}{'peak MiB':>10}"
    )
    total = 0.0
    for name in names:
        row = _child(args, name, {})
        total += row["first_call_s"]
        core_us = 1e6 * row["run_cores_busy"] / row["steps_per_s"]  # CPU time per run-step
        print(
            f"{name:<8}{row['first_call_s']:>13.1f}{row['compile_s']:>10.1f}{row['run_s']:>8.1f}"
            f"{row['steps_per_s']:>13,.0f}{core_us:>17.1f}{row['cores_busy']:>11.2f}"
            f"{row['peak_mib']:>10.0f}"
        )
    print(f"all agents, compile included (first calls): {total:.1f} s")


def _profile(args) -> None:
    """Run time of `args.profile` with each part of its step switched off (PROFILE_VARIANTS)."""
    from ppl_imitation.learning.agents import default_settings

    name = args.profile
    valid = default_settings(name)  # ValueError naming the valid agents
    print(f"{args.experiment}, {name}: {args.runs} runs x {args.steps} steps, run time per variant")
    print(f"{'variant':<42}{'run s':>8}{'run-steps/s':>13}{'share of default':>18}")
    base = None
    for label, overrides in PROFILE_VARIANTS.items():
        if any(k not in valid for k in overrides):
            continue
        row = _child(args, name, overrides)
        base = base or row["run_s"]
        saved = (base - row["run_s"]) / base
        share = "" if not overrides else f"{saved:>17.0%}"
        print(f"{label:<42}{row['run_s']:>8.1f}{row['steps_per_s']:>13,.0f}{share:>18}")
    print("share of default: the fraction of the default's run time that the variant saves")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="flagworld")
    parser.add_argument("--agents", nargs="+", default=None)
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument(
        "--devices", type=int, default=os.cpu_count(), help="CPU devices (default: the cores)"
    )
    parser.add_argument("--profile", metavar="AGENT", help="where the time goes for AGENT")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--overrides", default="{}", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        import jax

        jax.config.update("jax_num_cpu_devices", args.devices)
        _measure(args.experiment, args.agents[0], args.runs, args.steps, json.loads(args.overrides))
    elif args.profile:
        _profile(args)
    else:
        _table(args)


if __name__ == "__main__":
    main()
