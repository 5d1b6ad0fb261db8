"""Mutation testing of the verdict machinery: mutmut over `ppl_imitation/study/findings.py`.

Copies the git-tracked files (as they are in the work tree, so uncommitted edits count) to a
temporary folder, runs `mutmut run` there with the `[tool.mutmut]` table of pyproject.toml
(which file to mutate, which tests judge the mutants), reads each mutant's status back with
`mutmut results --all true`, prints the counts, the killed share and the mutants not killed,
and writes a JSON summary to `--out` (written to a temporary file beside it, then renamed).

The killed share is (killed + timeout) / all mutants. A timeout is a mutant the tests caught
by running past mutmut's limit (an endless loop, a pathological input), so it counts as
killed; "no tests" (no test reaches the mutated code), "suspicious" and every other status
stay in the denominator as not killed, so that an untested function lowers the share
instead of dropping out of it. Exit status 1 when the share is below `--threshold` (0.90),
2 for bad arguments or when mutmut could not run.

    .venv/bin/python -m benchmarks.mutation                   # 2 parallel children
    .venv/bin/python -m benchmarks.mutation --max-children 1 --keep
    make mutation

A full run takes about 35 minutes with one child on a 2-core machine (docs/testing.md,
"Mutation testing of the verdicts"). With
`--keep` the folder stays, and `mutmut show NAME` there shows a mutant's diff.
"""

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KILLED = ("killed", "timeout")  # the statuses that count as killed (the module docstring)
STATUSES = ("killed", "survived", "no tests", "timeout", "suspicious")  # always reported
RESULT_LINE = re.compile(r"^\s+(\S+): (.+)$")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"mutation: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _share(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m benchmarks.mutation", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--max-children", type=_positive_int, default=2, metavar="N",
        help="mutants tested at once (mutmut's --max-children; default 2)",
    )  # fmt: skip
    parser.add_argument(
        "--out", type=Path, default=Path("results/mutation.json"), metavar="PATH",
        help="the JSON summary (default results/mutation.json)",
    )  # fmt: skip
    parser.add_argument(
        "--threshold", type=_share, default=0.90, metavar="SHARE",
        help="exit 1 when the killed share is below it (default 0.90)",
    )  # fmt: skip
    parser.add_argument(
        "--keep", action="store_true",
        help="keep the temporary folder (for `mutmut show NAME` there)",
    )  # fmt: skip
    return parser


def _fail(message: str) -> None:
    print(f"mutation: error: {message}", file=sys.stderr)
    sys.exit(2)


def _mutmut_table() -> dict:
    try:
        table = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]
    except (OSError, KeyError, tomllib.TOMLDecodeError) as error:
        _fail(f"no [tool.mutmut] table in {ROOT / 'pyproject.toml'} ({error})")
    return table


def _copy_tracked(target: Path) -> int:
    """Copy the git-tracked files of the work tree to `target`; their number."""
    try:
        listed = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True
        ).stdout
    except (OSError, subprocess.CalledProcessError) as error:
        _fail(f"git ls-files failed in {ROOT} ({error})")
    count = 0
    for name in listed.decode().split("\0"):
        source = ROOT / name
        if not name or not source.is_file():  # deleted in the work tree, or a submodule
            continue
        (target / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, target / name)
        count += 1
    return count


def _git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, check=True, capture_output=True, text=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def parse_results(text: str) -> dict[str, str]:
    """Mutant name → status from the output of `mutmut results --all true`."""
    statuses = {}
    for line in text.splitlines():
        match = RESULT_LINE.match(line)
        if match:
            statuses[match[1]] = match[2].strip()
    return statuses


def summarize(statuses: dict[str, str]) -> dict:
    """Counts by status, the killed share ((killed + timeout) / all) and the mutants not
    killed (name → status, in mutmut's order)."""
    counts: dict[str, int] = {}
    for status in statuses.values():
        counts[status] = counts.get(status, 0) + 1
    killed = sum(counts.get(s, 0) for s in KILLED)
    total = len(statuses)
    return {
        "total": total,
        "counts": {s: counts.get(s, 0) for s in STATUSES} | counts,
        "killed_share": killed / total if total else 0.0,
        "not_killed": {name: s for name, s in statuses.items() if s not in KILLED},
    }


def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(
        "w", dir=path.parent, prefix=f".{path.name}.", suffix=".tmp", delete=False
    ) as file:
        json.dump(data, file, indent=2, ensure_ascii=False)
        file.write("\n")
    os.replace(file.name, path)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    # SIGTERM as SystemExit: mutmut is stopped and the temporary folder removed.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    out = args.out if args.out.is_absolute() else Path.cwd() / args.out
    if out.exists() and not out.is_file():
        _fail(f"--out: {str(args.out)!r} is not a file")
    if any(parent.exists() and not parent.is_dir() for parent in out.parents):
        _fail(f"--out: {str(args.out)!r} lies under a file")
    table = _mutmut_table()
    mutate = table.get("only_mutate", table.get("paths_to_mutate", []))
    tests = table.get("pytest_add_cli_args_test_selection", [])
    try:
        version = metadata.version("mutmut")
    except metadata.PackageNotFoundError:
        _fail("mutmut is not installed (pip install -e '.[dev]')")
    work = Path(tempfile.mkdtemp(prefix="ppl-mutation-"))
    try:
        count = _copy_tracked(work)
        print(f"mutation: copied {count} git-tracked files to {work}", flush=True)
        print(
            f"mutation: mutmut {version} run --max-children {args.max_children}: mutating "
            f"{', '.join(mutate)}, judged by {', '.join(tests)} (about 35 minutes with one child)",
            flush=True,
        )
        start = time.perf_counter()
        run = subprocess.run(
            [sys.executable, "-m", "mutmut", "run", "--max-children", str(args.max_children)],
            cwd=work,
        )
        wall = time.perf_counter() - start
        print(flush=True)
        if run.returncode != 0:
            _fail(f"mutmut run exited with status {run.returncode} (see its output above)")
        listed = subprocess.run(
            [sys.executable, "-m", "mutmut", "results", "--all", "true"],
            cwd=work, capture_output=True, text=True,
        )  # fmt: skip
        statuses = parse_results(listed.stdout)
        if listed.returncode != 0 or not statuses:
            _fail(f"mutmut results gave no mutants (status {listed.returncode}): {listed.stderr}")
    finally:
        if args.keep:
            print(f"mutation: kept {work} (`mutmut show NAME` there shows a mutant)")
        else:
            shutil.rmtree(work, ignore_errors=True)
    summary = summarize(statuses)
    counts, share = summary["counts"], summary["killed_share"]
    print(
        f"mutation: {summary['total']} mutants in {wall / 60:.1f} min "
        f"(--max-children {args.max_children}, {os.cpu_count()} cores)"
    )
    for status, n in counts.items():
        print(f"  {status:<12} {n:5d}")
    print(
        f"mutation: killed share (killed + timeout) / all = "
        f"{counts['killed'] + counts['timeout']} / {summary['total']} = {share:.1%} "
        f"(threshold {args.threshold:.0%})"
    )
    if summary["not_killed"]:
        print('mutation: not killed (docs/testing.md, "Mutation testing of the verdicts"):')
        for name, status in summary["not_killed"].items():
            print(f"  {name}: {status}")
    passed = share >= args.threshold
    _write_json(
        out,
        {
            "mutmut": version,
            "commit": _git_commit(),
            "mutate": mutate,
            "tests": tests,
            "max_children": args.max_children,
            "cores": os.cpu_count(),
            "wall_s": round(wall, 1),
            "denominator": "all mutants; killed = killed + timeout",
            "threshold": args.threshold,
            "passed": passed,
            **summary,
        },
    )
    print(f"mutation: summary in {args.out}")
    if not passed:
        print(
            f"mutation: killed share {share:.1%} below the threshold {args.threshold:.0%}",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
