"""The result tables of the README and the docs pages, generated from the shipped results.

`docs/results/NAME.nc` holds the per-run results of each paper experiment as
`ppl-imitation study` wrote them (`results/NAME/results.nc`: rewards and windowed curves per
agent, run and step, with the settings, commit and versions in the attributes). From them:

* every code block that follows a line `<!-- generated: KIND NAME -->` in `README.md` and in
  the pages under `docs/` (`docs/experiments.md`): `summary NAME` (the summary table of
  `reproduce NAME`), `findings NAME` (`ppl-imitation findings` of that experiment) and
  `findings paper` (of all six, Holm over the table);
* `docs/figures/NAME_summary.txt` (`summary.txt` of `reproduce NAME`).

    .venv/bin/python docs/results/generate.py           # rewrite them (make tables)
    .venv/bin/python docs/results/generate.py --check   # exit 1 naming each that differs

To ship new results: `ppl-imitation study --out results`, copy `results/NAME/results.nc` to
`docs/results/NAME.nc`, run this, and reread the prose around the tables.
"""

import argparse
import re
import sys
from pathlib import Path

from ppl_imitation.study import findings, outputs, results
from ppl_imitation.study.experiments import PAPER_EXPERIMENTS

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MARKER = "<!-- generated: "
MARK = re.compile(r"<!-- generated: (?P<name>[\w -]+?) -->\n```\n(?P<block>.*?)```", re.DOTALL)


def pages() -> list[Path]:
    """The README and every docs page that holds a generated table (a `MARKER` line)."""
    docs = sorted(path for path in DOCS.rglob("*.md") if MARKER in path.read_text())
    return [README, *docs]


def load(folder: Path = RESULTS) -> dict:
    """The shipped results of each paper experiment."""
    return {name: results.load(folder / f"{name}.nc") for name in PAPER_EXPERIMENTS}


def tables(datasets: dict) -> dict[str, str]:
    """Every generated table, by its marker's name."""
    out = {}
    for name, ds in datasets.items():
        out[f"summary {name}"] = results.format_summary(results.summarize(ds))
        out[f"findings {name}"] = findings.format_table(findings.evaluate_table([ds]))
    out["findings paper"] = findings.format_table(findings.evaluate_table(list(datasets.values())))
    return out


def fill(text: str, generated: dict[str, str], where: str = "README") -> str:
    """`text` with the block after each marker replaced by its table. ValueError (naming
    `where`) for a marker of no table, or one not followed at once by a code block."""
    if text.count(MARKER) != len(MARK.findall(text)):
        raise ValueError(f"{where}: a {MARKER}...--> line not followed by a ``` code block")

    def block(match: re.Match) -> str:
        name = match["name"]
        if name not in generated:
            raise ValueError(f"{where}: no table {name!r}; expected one of {', '.join(generated)}")
        return f"<!-- generated: {name} -->\n```\n{generated[name]}\n```"

    return MARK.sub(block, text)


def files(datasets: dict) -> dict[Path, str]:
    """Every generated file and its text."""
    generated = tables(datasets)
    out = {path: fill(path.read_text(), generated, str(path.relative_to(ROOT))) for path in pages()}
    for name, ds in datasets.items():
        table = results.format_summary(results.summarize(ds))
        out[ROOT / "docs" / "figures" / f"{name}_summary.txt"] = (
            outputs.summary_title(ds) + table + "\n"
        )
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if stale")
    args = parser.parse_args()
    stale = []
    for path, text in files(load()).items():
        if path.read_text() != text:
            stale.append(path)
            if not args.check:
                outputs.write_files(path.parent, {path.name: lambda p, t=text: p.write_text(t)})
    for path in stale:
        print(f"{'stale' if args.check else 'rewrote'}: {path.relative_to(ROOT)}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
