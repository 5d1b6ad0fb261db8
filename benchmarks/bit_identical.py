"""Is a change bit-identical? Every experiment's runs at this tree against a base commit's.

For a restructuring that must not change a single bit (a module moved, a name changed): a
detached `git worktree` of `BASE` (default `HEAD`, so that uncommitted changes are what is
checked) runs `ppl-imitation reproduce NAME` for each experiment, then this tree does the same,
each in a fresh process with the compile cache off; then, per experiment, every agent's
rewards and the recorded config (settings, registry agents, learner parameters) must be
equal. Prints one line per experiment and exits 1 when any differs. The testing presets by
default; `--runs` and `--steps` for other sizes (the paper's 50 x its horizon is hours);
`--setting NAME` runs each experiment under that setting. Ctrl-C stops with one line (exit
130) and removes the worktree.

    .venv/bin/python -m benchmarks.bit_identical                       # against HEAD
    .venv/bin/python -m benchmarks.bit_identical --base 6aadf17 --experiments loop chain
    .venv/bin/python -m benchmarks.bit_identical --setting prior-0.1 --experiments chain
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ppl_imitation.study import results
from ppl_imitation.study.experiments import EXPERIMENTS, under_setting

ROOT = Path(__file__).resolve().parents[1]


def _reproduce(tree: Path, name: str, out: Path, args) -> Path:
    # `python -m ppl_imitation`: the command line wherever a commit keeps its module
    command = [
        sys.executable,
        "-m",
        "ppl_imitation",
        "reproduce",
        name,
        "--out",
        str(out),
    ]
    command += ["--quiet"] + (["--testing"] if args.runs is None else ["--runs", str(args.runs)])
    command += ["--steps", str(args.steps)] if args.steps else []
    command += ["--setting", args.setting] if args.setting else []
    env = os.environ | {"PPL_IMITATION_CACHE": ""}
    run = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True)
    if run.returncode:
        sys.exit(f"{tree.name}: reproduce {name} failed:\n{run.stderr[-2000:]}")
    return out / (f"{name}@{args.setting}" if args.setting else name) / "results.nc"


def compare(base_path: Path, new_path: Path) -> list[str]:
    """What differs between two results files of one experiment (nothing: `[]`)."""
    base, new = results.load(base_path), results.load(new_path)
    if list(base.agent.values) != list(new.agent.values):
        return [f"agents {list(base.agent.values)} != {list(new.agent.values)}"]
    differ = [
        f"rewards of {agent}"
        for agent in base.agent.values
        if not np.array_equal(base.reward.sel(agent=agent), new.reward.sel(agent=agent))
    ]
    config_base, config_new = json.loads(base.attrs["config"]), json.loads(new.attrs["config"])
    return differ + [f"config {k}" for k in config_base if config_base[k] != config_new.get(k)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", default="HEAD", help="the commit to compare with (HEAD)")
    parser.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS), metavar="NAME")
    parser.add_argument("--runs", type=int, help="runs per agent (default: the testing preset)")
    parser.add_argument("--steps", type=int, help="steps per run (default: the preset's)")
    parser.add_argument("--setting", help="run each experiment under this setting (see `list`)")
    args = parser.parse_args()
    unknown = [n for n in args.experiments if n not in EXPERIMENTS]
    if unknown:
        print(f"experiments: unknown {', '.join(unknown)}", file=sys.stderr)
        return 2
    if args.setting:
        try:
            for name in args.experiments:
                under_setting(EXPERIMENTS[name], args.setting)
        except ValueError as error:
            print(error, file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory(prefix="bit-identical-") as scratch:
        scratch = Path(scratch)
        base_tree = scratch / "base"
        add = ["git", "worktree", "add", "--detach", "--quiet", str(base_tree), args.base]
        if subprocess.run(add, cwd=ROOT, capture_output=True, text=True).returncode:
            print(f"base: {args.base!r} is not a commit of {ROOT}", file=sys.stderr)
            return 2
        try:
            failed = 0
            for name in args.experiments:
                print(f"{name}: running at {args.base} and at this tree", flush=True)
                old = _reproduce(base_tree, name, scratch / "out-base", args)
                new = _reproduce(ROOT, name, scratch / "out-new", args)
                differ = compare(old, new)
                failed += bool(differ)
                print(f"{name}: " + ("DIFFERS: " + ", ".join(differ) if differ else "identical"))
        except KeyboardInterrupt:
            print(f"bit-identical: interrupted during {name}; nothing kept", file=sys.stderr)
            return 130
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT)
    print(f"{len(args.experiments) - failed} of {len(args.experiments)} experiments identical")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
