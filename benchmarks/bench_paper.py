"""Benchmark: the paper's six experiments in one command, as a user meets it.

Runs `ppl-imitation study paper` in a fresh process and an empty folder, with an empty compile
cache, and prints its wall time, the cores it kept busy (CPU time of the command and its
workers over the wall time), the peak resident memory of its largest process (a worker), and
when each experiment's last task finished (from the study's line per finished task).

    .venv/bin/python -m benchmarks.bench_paper              # 50 runs, default horizons
    .venv/bin/python -m benchmarks.bench_paper --testing    # the testing preset (minutes)
    .venv/bin/python -m benchmarks.bench_paper --workers 1
"""

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time

# The study's line for a finished task: "  7/42 flagworld BE runs 0-49, 103 s".
TASK_LINE = re.compile(r"^\s+\d+/\d+ (\S+) \S+ runs \d+-\d+, (\d+) s$")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--testing", action="store_true", help="the testing preset")
    parser.add_argument("--workers", type=int, help="default: the study's (one per core)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", "ppl_imitation.study.cli", "study", "paper", "--out", out]
        command += ["--testing"] * args.testing
        command += ["--workers", str(args.workers)] if args.workers else []
        env = os.environ | {"PPL_IMITATION_CACHE": cache}
        start = time.perf_counter()
        run = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
        wall = time.perf_counter() - start
    if run.returncode:
        raise SystemExit(f"bench_paper: the study failed: {run.stderr.strip()[-500:]}")
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    finished = {}
    for line in run.stdout.splitlines():
        match = TASK_LINE.match(line)
        if match:
            finished[match[1]] = max(finished.get(match[1], 0), int(match[2]))
    preset = "testing preset" if args.testing else "50 runs, default horizons"
    print(f"ppl-imitation study paper ({preset}), empty compile cache, fresh process:")
    print(f"  wall {wall:.0f} s; cores busy {(usage.ru_utime + usage.ru_stime) / wall:.2f}")
    print(f"  peak resident memory of the largest process {usage.ru_maxrss / 2**20:.2f} GiB")
    print("  each experiment's last task finished after (s, from the first task's start):")
    for name, seconds in sorted(finished.items(), key=lambda item: item[1]):
        print(f"    {name:<22} {seconds:>6}")


if __name__ == "__main__":
    main()
