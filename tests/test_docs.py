"""The docstring examples of the package run as doctests; the notebooks are as nbstripout
leaves them (the site renders them as committed).

The site itself is built by `make docs` (strict mkdocs, part of `make test`).
"""

import doctest
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import ppl_imitation

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted(
    str(path) for name in ("notebooks", "validation") for path in (ROOT / name).glob("*.ipynb")
)
FLAGS = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS


def _doctests():
    finder = doctest.DocTestFinder()
    names = [ppl_imitation.__name__] + [
        info.name for info in pkgutil.walk_packages(ppl_imitation.__path__, "ppl_imitation.")
    ]
    tests = []
    for name in names:
        module = importlib.import_module(name)
        tests += [test for test in finder.find(module, name) if test.examples]
    return tests


DOCTESTS = _doctests()


def test_the_examples_are_found():
    names = {test.name for test in DOCTESTS}
    assert "ppl_imitation.posterior.mentor_action_posterior" in names
    assert "ppl_imitation.domains.make_domain" in names


@pytest.mark.parametrize("test", DOCTESTS, ids=[test.name for test in DOCTESTS])
def test_docstring_examples(test):
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    runner.run(test, out=lambda text: print(text, end=""))
    assert runner.failures == 0, f"{runner.failures} failing example(s) in {test.name}"


def test_notebooks_are_stripped_as_nbstripout_strips_them():
    result = subprocess.run(
        [sys.executable, "-m", "nbstripout", "--keep-id", "--verify", *NOTEBOOKS],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_site_loads_no_script_from_elsewhere():
    # MathJax ships with the site (docs/javascripts/vendor/), so equations render offline.
    config = (ROOT / "mkdocs.yml").read_text()
    block = config.split("extra_javascript:\n", 1)[1].split("\n\n", 1)[0]
    scripts = [line.strip()[2:] for line in block.splitlines() if line.strip().startswith("- ")]
    assert scripts and all("://" not in s and (ROOT / "docs" / s).is_file() for s in scripts)
    (url,) = [line for line in config.splitlines() if "custom_mathjax_url:" in line]
    url = url.split("custom_mathjax_url:", 1)[1].split("#", 1)[0].strip()
    # Relative to a notebook's page, one folder below the site's root (site/notebooks/NAME.html).
    assert url.startswith("../") and (ROOT / "docs" / url.removeprefix("../")).is_file(), url
    assert url.removeprefix("../") in scripts


PAPER_EXPERIMENTS = ("loop", "chain", "flagworld", "flagworld-moved-goal", "tutoring", "nosouth")


@pytest.mark.parametrize("experiment", PAPER_EXPERIMENTS)
def test_the_readme_quotes_the_shipped_summary(experiment):
    """The table under `ppl-imitation reproduce NAME` in the README is the run's summary
    shipped beside its figure (`docs/figures/NAME_summary.txt`, less its title line)."""
    readme = (ROOT / "README.md").read_text()
    start = readme.index(f"`ppl-imitation reproduce {experiment}` (50 runs")
    block = readme[readme.index("```\n", start) + 4 :]
    block = block[: block.index("```")]
    shipped = (ROOT / "docs" / "figures" / f"{experiment}_summary.txt").read_text()
    assert shipped.startswith(f"{experiment}: 50 runs x ")
    assert block.strip() == shipped.split("\n", 1)[1].strip()
