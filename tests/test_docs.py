"""The docstring examples of the package run as doctests; the notebooks are as nbstripout
leaves them (the site renders them as committed).

The site itself is built by `make docs` (strict mkdocs, part of `make test`).
"""

import doctest
import importlib
import importlib.util
import pkgutil
import re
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
        if module.__name__ == name:  # not an alias (`ppl_imitation.posterior`) a second time
            tests += [test for test in finder.find(module, name) if test.examples]
    return tests


DOCTESTS = _doctests()


def test_the_examples_are_found():
    names = {test.name for test in DOCTESTS}
    assert "ppl_imitation.inference.posterior.mentor_action_posterior" in names
    assert "ppl_imitation.learning.domains.make_domain" in names


@pytest.mark.parametrize("test", DOCTESTS, ids=[test.name for test in DOCTESTS])
def test_docstring_examples(test):
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    runner.run(test, out=lambda text: print(text, end=""))
    assert runner.failures == 0, f"{runner.failures} failing example(s) in {test.name}"


def test_docstrings_are_markdown_as_the_site_renders_them():
    # mkdocstrings renders Markdown: a reST double-backtick literal shows its backticks.
    sources = [*(ROOT / "ppl_imitation").rglob("*.py"), *(ROOT / "validation").glob("*.py")]
    offenders = [
        f"{path.relative_to(ROOT)}:{number}"
        for path in sources
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"(?<!`)``[^`]", line)
    ]
    assert not offenders, f"reST literals (``x``) where Markdown (`x`) renders: {offenders}"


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


def _generator():
    spec = importlib.util.spec_from_file_location("generate", ROOT / "docs/results/generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_tables_and_summaries_are_generated_from_the_shipped_results():
    """Every generated table of the README and of the docs pages (`docs/experiments.md`) and
    every `docs/figures/NAME_summary.txt` is what `docs/results/generate.py` makes of the
    shipped `docs/results/NAME.nc` (`make tables`)."""
    generate = _generator()
    datasets = generate.load()
    for name, ds in datasets.items():  # the paper's protocol: 50 runs at its horizon, seed 0
        assert (ds.attrs["experiment"], ds.sizes["run"], ds.attrs["seed"]) == (name, 50, 0)
    expected = generate.files(datasets)
    experiments = ROOT / "docs" / "experiments.md"
    pages = {path: text for path, text in expected.items() if path.suffix == ".md"}
    assert set(pages) == {generate.README, experiments}
    names = {path: [m["name"] for m in generate.MARK.finditer(t)] for path, t in pages.items()}
    assert names[generate.README] == ["findings paper"]  # the README's table of all findings
    assert sorted(names[experiments]) == sorted(generate.tables(datasets))  # each table, once
    assert len(names[experiments]) == 2 * len(datasets) + 1
    for path, text in expected.items():
        assert path.read_text() == text, f"{path.relative_to(ROOT)}: run `make tables`"


def test_the_generator_rewrites_a_stale_table_and_refuses_a_broken_marker():
    generate = _generator()
    stale = "text\n<!-- generated: summary loop -->\n```\nold\n```\nmore\n"
    assert generate.fill(stale, {"summary loop": "new"}) == stale.replace("old", "new")
    with pytest.raises(ValueError, match="page.md: no table 'summary loop'"):
        generate.fill(stale, {"summary chain": "new"}, "page.md")
    with pytest.raises(ValueError, match="page.md: .* not followed by a ``` code block"):
        generate.fill("<!-- generated: summary loop -->\n\n```\nold\n```\n", {}, "page.md")


def test_the_findings_command_on_the_shipped_results_prints_the_pages_table():
    """`ppl-imitation findings docs/results/*.nc`, as a reader runs it, prints the table of all
    the paper's findings of the README and of the experiments page, verdicts and Holm's column
    included."""
    printed = subprocess.run(
        [sys.executable, "-m", "ppl_imitation.study.cli", "findings"]
        + sorted(str(p) for p in (ROOT / "docs" / "results").glob("*.nc")),
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for page in ("README.md", "docs/experiments.md"):
        text = (ROOT / page).read_text()
        table = text.split("<!-- generated: findings paper -->\n```\n")[1].split("```")[0]
        assert printed == table, page
