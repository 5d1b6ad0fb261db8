"""Two results files of one experiment, agent by agent: are they the same in distribution?

For a change that draws other random numbers (a new sampler) but should leave the agents'
behaviour as it was: per agent in both files, the difference of the means (new − old) of
the final-window reward (the last window of `results.windowed`) and of the total reward,
with its two-sample standard error (Welch; conservative, since the runs of the two files with
one key share the environment's and the mentors' draws) and z = difference / SE. |z| < 2
for most agents is what a correct change gives; identical files give 0 ± 0.

    .venv/bin/python -m benchmarks.compare_results OLD/results.nc NEW/results.nc
"""

import argparse

import numpy as np

from ppl_imitation.study import results


def _per_run(ds, agent):
    reward = ds.reward.sel(agent=agent)
    final = results.windowed(reward.values)[..., -1]
    return {"final": final, "total": reward.sum("step").values}


def compare(old, new) -> list[dict]:
    """One row per agent in both datasets: name, then (difference, SE, z) per quantity."""
    rows = []
    for agent in [str(a) for a in old.agent.values if a in new.agent.values]:
        a, b = _per_run(old, agent), _per_run(new, agent)
        row = {"agent": agent}
        for quantity in ("final", "total"):
            x, y = a[quantity], b[quantity]
            diff = y.mean() - x.mean()
            se = np.sqrt(x.var(ddof=1) / x.size + y.var(ddof=1) / y.size)
            row[quantity] = (diff, se, diff / se if se > 0 else 0.0)
        rows.append(row)
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old")
    parser.add_argument("new")
    args = parser.parse_args(argv)
    try:
        old, new = results.load(args.old), results.load(args.new)
    except (OSError, ValueError) as error:
        parser.exit(2, f"compare_results: error: {error}\n")
    print(f"{old.attrs['experiment']}: new − old, mean ± SE (z)")
    print(f"{'agent':10} {'final window':>28} {'total reward':>28}")
    for row in compare(old, new):
        cells = [f"{d:+9.2f} ± {s:6.2f} ({z:+5.2f})" for d, s, z in (row["final"], row["total"])]
        print(f"{row['agent']:10} {cells[0]:>28} {cells[1]:>28}")


if __name__ == "__main__":
    main()
