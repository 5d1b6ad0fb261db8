"""Every notebook in `notebooks/` and `validation/` runs top to bottom, and is committed clean.

The switch: the first code cell of every notebook sets `QUICK`, which selects small parameters,
in two lines (`test_notebook_has_the_switch`):

    QUICK = False  # True: small parameters, a run of about ... (notebooks/README.md)
    QUICK = QUICK or os.environ.get("PPL_IMITATION_QUICK") == "1"  # the tests set it

so a student flips the first line by hand, and the environment variable `PPL_IMITATION_QUICK=1`
turns it on without editing. The default test runs each notebook of `notebooks/` in QUICK mode
(those of `validation/` in QUICK mode are slow tests: the reports' own `--quick` tests cover
their functions); the `slow` tests (`make test-slow`) run them all with their full parameters.
The first Markdown cell of every notebook states its run time in both modes and shows its key
figure, the thumbnail below (`test_notebook_states_its_run_time_and_figure`), so that the
site's page of a notebook committed without outputs shows a figure.

The kernel is the Python running pytest (`sys.executable`, i.e. the project's venv), through a
kernel spec written to a temporary directory put first on `JUPYTER_PATH`, so nothing is
installed into `~/.local` and a user's own `python3` kernel spec cannot shadow it.

A notebook fails if a cell raises or writes to stderr (where the kernel's warnings go: pytest's
`filterwarnings = error` does not reach the kernel process). No warning is ignored here: the
notebooks that import NumPyro filter tqdm's "IProgress not found" themselves (their first code
cell: NumPyro imports `tqdm.auto`, which warns in a Jupyter kernel without ipywidgets, not a
dependency), so a student's plain install prints nothing either.

Committed notebooks carry no outputs, execution counts, timings or widget state. To strip them:

    .venv/bin/python -m tests.test_notebooks --strip [FILE.ipynb ...]   # default: all of them

The thumbnails (`docs/figures/notebooks/`, one key figure per notebook, shown by the notebooks'
first cells and the gallery, docs/gallery.md; from a run at the notebooks' full parameters, so
that a figure of 50 runs shows 50 runs; about 20 minutes):

    .venv/bin/python -m tests.test_notebooks --thumbnails [FILE.ipynb ...]   # default: all
"""

import base64
import json
import os
import sys
import tempfile
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIRS = ("notebooks", "validation")
NOTEBOOKS = sorted(path for name in NOTEBOOK_DIRS for path in (ROOT / name).glob("*.ipynb"))
QUICK_SWITCH = "PPL_IMITATION_QUICK"
KERNEL_NAME = "ppl-imitation-test"
CELL_TIMEOUT_S = 600  # per cell; QUICK notebooks take well under a minute in all
FULL_CELL_TIMEOUT_S = 3600  # per cell at full parameters: the validation reports' NUTS replicates
THUMBNAIL_DIR = ROOT / "docs" / "figures" / "notebooks"
THUMBNAILS = {  # notebook -> index of its key figure among its PNG outputs
    "01_dirichlet_updates.ipynb": 1,
    "02_imitation_by_hand.ipynb": 1,
    "03_numpyro_joint_model.ipynb": 3,
    "04_agents_in_flagworld.ipynb": 1,
    "05_misleading_priors_nosouth.ipynb": 1,
    "on_history_check.ipynb": 0,
    "posterior_validation.ipynb": 1,
}


def _ids(paths):
    return [str(path.relative_to(ROOT)) for path in paths]


def _dirty(nb) -> list[str]:
    """What makes a notebook unclean: outputs, execution counts or timings, widget state."""
    problems = []
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        if cell.get("outputs"):
            problems.append(f"cell {index} has outputs")
        if cell.get("execution_count") is not None:
            problems.append(f"cell {index} has an execution count")
        if "execution" in cell.get("metadata", {}):
            problems.append(f"cell {index} has execution timings in its metadata")
    if "widgets" in nb.metadata:
        problems.append("notebook metadata holds widget state")
    return problems


def strip(nb):
    """Remove outputs, execution counts, timings and widget state (in place); returns `nb`."""
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
            cell.metadata.pop("execution", None)
    nb.metadata.pop("widgets", None)
    return nb


@pytest.fixture(scope="session")
def jupyter_path(tmp_path_factory):
    """A Jupyter data directory with one kernel spec: `sys.executable -m ipykernel_launcher`."""
    return _kernel_spec(tmp_path_factory.mktemp("jupyter"))


def _kernel_spec(root: Path) -> Path:
    spec_dir = root / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "ppl_imitation (test)",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    return root


def _execute(path: Path, jupyter_path: Path, *, quick: bool):
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    env = dict(os.environ, **{QUICK_SWITCH: "1" if quick else "0"})
    env.setdefault("JAX_PLATFORMS", "cpu")
    env.pop("MPLBACKEND", None)  # let the kernel use the inline backend
    client = NotebookClient(
        nb,
        kernel_name=KERNEL_NAME,
        timeout=CELL_TIMEOUT_S if quick else FULL_CELL_TIMEOUT_S,
        resources={"metadata": {"path": str(path.parent)}},
    )
    # JUPYTER_PATH comes first in the kernel spec search path. The client owns its kernel
    # manager, so it shuts the kernel down and closes its channels when done; `env` reaches
    # the kernel process through the manager's launch arguments.
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JUPYTER_PATH", str(jupyter_path), prepend=os.pathsep)
        client.execute(env=env)
    stderr = [
        f"cell {index}: {output.text.strip()}"
        for index, cell in enumerate(nb.cells)
        if cell.cell_type == "code"
        for output in cell.outputs
        if output.output_type == "stream" and output.name == "stderr"
    ]
    assert not stderr, f"{path.name} wrote to stderr:\n" + "\n".join(stderr)
    return nb


def test_notebooks_found():
    assert NOTEBOOKS, f"no notebooks under {NOTEBOOK_DIRS}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_committed_clean(path):
    problems = _dirty(nbformat.read(path, as_version=4))
    assert not problems, f"{path.name}: {'; '.join(problems)} (strip it: see this module's doc)"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_has_the_switch(path):
    """The first code cell sets `QUICK = False  # ...` (flipped by hand), then ORs in the
    environment variable (set by the tests), as this module's doc says."""
    nb = nbformat.read(path, as_version=4)
    first_code = next(cell.source for cell in nb.cells if cell.cell_type == "code")
    lines = first_code.splitlines()
    assert any(line.startswith("QUICK = False  # True: ") for line in lines), (
        f"{path.name}: its first code cell must set `QUICK = False  # True: ...` on a line"
    )
    switch = f'QUICK = QUICK or os.environ.get("{QUICK_SWITCH}") == "1"'
    assert any(line.startswith(switch) for line in lines), (
        f"{path.name}: its first code cell must read {QUICK_SWITCH} as `{switch}`"
    )
    flip = next(i for i, line in enumerate(lines) if line.startswith("QUICK = False"))
    assert lines[flip + 1].startswith(switch), f"{path.name}: the two QUICK lines go together"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_states_its_run_time_and_figure(path):
    """The first Markdown cell: a run-time line for both modes, and the key figure (a
    committed thumbnail, by a path relative to the notebook that resolves)."""
    nb = nbformat.read(path, as_version=4)
    first_md = next(cell.source for cell in nb.cells if cell.cell_type == "markdown")
    assert "Run time: " in first_md and "`QUICK = True`" in first_md, (
        f"{path.name}: its first Markdown cell must state its run time, full and QUICK"
    )
    thumbnail = THUMBNAIL_DIR / f"{path.stem}.png"
    link = Path(os.path.relpath(thumbnail, path.parent)).as_posix()
    assert f"![key figure]({link})" in first_md, (
        f"{path.name}: its first Markdown cell must show its key figure, ![key figure]({link})"
    )
    assert thumbnail.is_file(), f"{path.name}: no thumbnail {thumbnail} (see `--thumbnails`)"


# The validation notebooks run the validation reports' own functions, whose `--quick` reports
# `tests/validation/` runs by default; their QUICK runs (7 min of CPU together, most of it the
# NUTS replicates) are slow tests, beside their full runs.
QUICK_RUNS = [
    pytest.param(path, marks=pytest.mark.slow) if path.parent.name == "validation" else path
    for path in NOTEBOOKS
]


@pytest.mark.parametrize("path", QUICK_RUNS, ids=_ids(NOTEBOOKS))
def test_notebook_runs_quick(path, jupyter_path):
    _execute(path, jupyter_path, quick=True)


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_runs_full(path, jupyter_path):
    _execute(path, jupyter_path, quick=False)


def write_thumbnails(paths=NOTEBOOKS) -> None:
    """Run the notebooks (full parameters; default: all) and write each key figure to
    `THUMBNAIL_DIR/<name>.png`."""
    THUMBNAIL_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as root:
        jupyter = _kernel_spec(Path(root))
        for path in paths:
            print(f"running {path.relative_to(ROOT)}", flush=True)
            nb = _execute(path, jupyter, quick=False)
            images = [
                output.data["image/png"]
                for cell in nb.cells
                if cell.cell_type == "code"
                for output in cell.outputs
                if "image/png" in output.get("data", {})
            ]
            index = THUMBNAILS.get(path.name, 0)
            if index >= len(images):
                raise SystemExit(f"{path.name}: {len(images)} figures, no figure {index}")
            target = THUMBNAIL_DIR / f"{path.stem}.png"
            target.write_bytes(base64.b64decode(images[index]))
            print(f"  figure {index} of {len(images)} -> {target.relative_to(ROOT)}")


def main(argv: list[str]) -> int:
    """`--strip [FILE...]`: strip notebooks; `--thumbnails [FILE...]`: their README figures
    (default: all notebooks)."""
    if argv and argv[0] == "--thumbnails":
        write_thumbnails([Path(name).resolve() for name in argv[1:]] or NOTEBOOKS)
        return 0
    if not argv or argv[0] != "--strip":
        print(__doc__)
        return 2
    for name in argv[1:] or NOTEBOOKS:
        nb = nbformat.read(name, as_version=4)
        if _dirty(nb):
            nbformat.write(strip(nb), name)
            print(f"stripped {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
