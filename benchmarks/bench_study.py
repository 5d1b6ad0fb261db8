"""Benchmark: the overhead of one task of `ppl-imitation study`.

Runs one small study (default: Chain's EGBS, 50 runs x 2,000 steps, on an embedded cluster of
`--workers` workers) with the runs split into tasks of each `--sizes` runs, each study in a
fresh process and folder, after one untimed study of each size that fills the compile cache
(so that the timed ones load every program: what a task costs past its own compute). The
overhead per task is the extra wall time over the one-task study, per extra task:

    overhead = (wall(k tasks) - wall(1 task)) / (k - 1)

    .venv/bin/python -m benchmarks.bench_study
    .venv/bin/python -m benchmarks.bench_study --experiment flagworld --agent BE --steps 1000
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time


def _study(args, size: int, out: str) -> float:
    command = [sys.executable, "-m", "ppl_imitation.study.cli", "study"]
    command += ["--experiments", args.experiment, "--agents", args.agent]
    command += ["--runs", str(args.runs), "--steps", str(args.steps), "--quiet"]
    command += ["--runs-per-task", str(size), "--workers", str(args.workers), "--out", out]
    start = time.perf_counter()
    run = subprocess.run(command, capture_output=True, text=True)
    if run.returncode:
        raise SystemExit(f"bench_study: the study failed: {run.stderr.strip()[-500:]}")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="chain")
    parser.add_argument("--agent", default="EGBS")
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 25, 10, 5])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["PPL_IMITATION_CACHE"] = cache
        with tempfile.TemporaryDirectory() as folder:
            for size in args.sizes:  # fill the compile cache with every shape
                _study(args, size, f"{folder}/warm-{size}")
            walls = {size: [] for size in args.sizes}
            for repeat in range(args.repeats):  # alternated, so drifts hit every size alike
                for size in args.sizes:
                    walls[size].append(_study(args, size, f"{folder}/{repeat}-{size}"))
    base_size = max(args.sizes)
    base = min(walls[base_size])
    base_tasks = -(-args.runs // base_size)
    print(
        f"{args.experiment} {args.agent}, {args.runs} runs x {args.steps} steps, "
        f"{args.workers} worker(s), warm compile cache, minimum of {args.repeats}:"
    )
    print(f"{'runs/task':>9}  {'tasks':>5}  {'wall s':>7}  {'overhead/task s':>15}")
    for size in args.sizes:
        tasks = -(-args.runs // size)
        wall = min(walls[size])
        extra = (wall - base) / (tasks - base_tasks) if tasks > base_tasks else float("nan")
        print(f"{size:>9}  {tasks:>5}  {wall:>7.2f}  {extra:>15.3f}")


if __name__ == "__main__":
    main()
