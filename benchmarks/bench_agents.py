"""Benchmark: every agent on an experiment's domain, vectorised harness vs the NumPy reference.

Prints, per agent: compile time, run time, run-steps/s, peak resident memory, and the
NumPy reference's run-steps/s on the same kind of work (measured on fewer steps: it is a
plain Python loop, so its speed per step does not depend on the horizon).

    .venv/bin/python -m benchmarks.bench_agents                    # flagworld, 50 x 5000
    .venv/bin/python -m benchmarks.bench_agents --agents EGPS --runs 10 --steps 1000

Each agent runs in its own subprocess so that its compile cache and peak memory are its own.

Where the time goes (`--profile AGENT`): the agent's run time with one part of its step
switched off or made cheaper through its public settings (no prioritized-sweeping backups, no
full redraws, exact instead of sampled mentor weights, one sampled MDP instead of five); the
difference to the default is the cost of that part.

    .venv/bin/python -m benchmarks.bench_agents --profile BEBI --runs 50 --steps 2000
"""

import argparse
import json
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


def _measure(
    experiment_name: str,
    agent_name: str,
    runs: int,
    steps: int,
    ref_steps: int,
    overrides: dict,
):
    """Run in a fresh process: JAX compile + run, then the reference; print one JSON line."""
    import jax
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from ppl_imitation import agents, domains, harness
    from ppl_imitation.experiments import agent_settings, evaluation_key, get_experiment
    from tests import reference_agents

    experiment = get_experiment(experiment_name)
    learner = domains.make_domain(experiment.domain)
    mentor = domains.make_domain(domains.mentor_domain(experiment.domain))
    settings = agent_settings(experiment, agent_name) | overrides
    agent = agents.make_agent(agent_name, learner, **settings)
    key = evaluation_key(0)

    start = time.perf_counter()
    first = harness.run_many(key, agent, learner, mentor, num_runs=runs, num_steps=steps)
    total_first = time.perf_counter() - start
    start = time.perf_counter()
    harness.run_many(key, agent, learner, mentor, num_runs=runs, num_steps=steps)
    run_time = time.perf_counter() - start

    ref_time = float("nan")
    if ref_steps > 0:
        start = time.perf_counter()
        reference_agents.run_reference(
            jax.random.key(0), agent, learner, mentor, num_steps=ref_steps
        )
        ref_time = time.perf_counter() - start
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        json.dumps(
            {
                "agent": agent_name,
                "compile_s": max(total_first - run_time, 0.0),
                "first_call_s": total_first,
                "run_s": run_time,
                "steps_per_s": runs * steps / run_time,
                "ref_steps_per_s": ref_steps / ref_time,
                "peak_mib": peak_mib,
                "mean_reward": float(np.mean(first)),
            }
        )
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="flagworld")
    parser.add_argument("--agents", nargs="+", default=None)
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--ref-steps", type=int, default=300, help="steps of the reference")
    parser.add_argument("--profile", metavar="AGENT", help="where the time goes for AGENT")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--overrides", default="{}", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        overrides = json.loads(args.overrides)
        _measure(args.experiment, args.agents[0], args.runs, args.steps, args.ref_steps, overrides)
        return
    if args.profile:
        _profile(args)
        return

    from ppl_imitation.experiments import get_experiment

    names = args.agents or list(get_experiment(args.experiment).agents)
    print(f"{args.experiment}: {args.runs} runs x {args.steps} steps per agent")
    header = (
        f"{'agent':<8}{'compile s':>10}{'run s':>8}{'first call s':>13}{'run-steps/s':>13}"
        f"{'reference/s':>13}{'speed-up':>10}{'peak MiB':>10}"
    )
    print(header)
    total = 0.0
    for name in names:
        row = _child(args, name, args.ref_steps, {})
        total += row["first_call_s"]
        print(
            f"{name:<8}{row['compile_s']:>10.1f}{row['run_s']:>8.1f}{row['first_call_s']:>13.1f}"
            f"{row['steps_per_s']:>13,.0f}{row['ref_steps_per_s']:>13,.0f}"
            f"{row['steps_per_s'] / row['ref_steps_per_s']:>9.0f}x{row['peak_mib']:>10.0f}"
        )
    print(f"all agents, compile included (first calls): {total:.1f} s")


def _child(args, name: str, ref_steps: int, overrides: dict) -> dict:
    """Measure one agent (with settings `overrides`) in a fresh process."""
    command = [
        sys.executable, "-m", "benchmarks.bench_agents", "--child",
        "--experiment", args.experiment, "--agents", name,
        "--runs", str(args.runs), "--steps", str(args.steps),
        "--ref-steps", str(ref_steps), "--overrides", json.dumps(overrides),
    ]  # fmt: skip
    out = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    if out.returncode != 0:
        sys.exit(f"benchmark of {name} {overrides} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _profile(args) -> None:
    """Run time of `args.profile` with each part of its step switched off (PROFILE_VARIANTS)."""
    from ppl_imitation.agents import agent_settings

    name = args.profile
    valid = agent_settings(name)  # ValueError naming the valid agents
    print(f"{args.experiment}, {name}: {args.runs} runs x {args.steps} steps, run time per variant")
    print(f"{'variant':<42}{'run s':>8}{'run-steps/s':>13}{'share of default':>18}")
    base = None
    for label, overrides in PROFILE_VARIANTS.items():
        if any(k not in valid for k in overrides):
            continue
        row = _child(args, name, 0, overrides)
        base = base or row["run_s"]
        saved = (base - row["run_s"]) / base
        share = "" if not overrides else f"{saved:>17.0%}"
        print(f"{label:<42}{row['run_s']:>8.1f}{row['steps_per_s']:>13,.0f}{share:>18}")
    print("share of default: the fraction of the default's run time that the variant saves")


if __name__ == "__main__":
    main()
