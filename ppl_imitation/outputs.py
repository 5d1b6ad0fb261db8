"""Output files that are never half-written, and the files of one results dataset.

`prepare_folder` checks (or makes) a folder before any compute; `write_files` writes files to
temporary files beside their targets and renames them into place together, so a folder holds
one complete set of outputs or the previous one (docs/protocol.md). `output_writers` are the
writers of a dataset's outputs (`results.nc`, `curves.png`, `summary.txt`, `summary.csv`).
"""

import os
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import xarray as xr

from ppl_imitation import plots, results

TEMP_PREFIX = ".ppl-tmp-"  # temporary files in an output folder, renamed into place when done
# Held while outputs are renamed into place; `ppl-imitation` takes it before exiting on Ctrl-C.
COMMIT_LOCK = threading.Lock()
_UMASK = os.umask(0o022)
os.umask(_UMASK)
FILE_MODE = 0o666 & ~_UMASK  # what open() would give (mkstemp's files are 0o600)


class Reporter(Protocol):
    """What writing outputs reports to (`reproduce.Progress` is one): `line` shows a line,
    `check` raises KeyboardInterrupt when a stop was requested."""

    def line(self, text: str) -> None: ...

    def check(self) -> None: ...


def prepare_folder(folder: Path) -> Path:
    """Make `folder` (and its parents) and check that files can be written in it; remove
    temporary files that an earlier, killed run left. ValueError if it cannot be written."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=TEMP_PREFIX)
        os.close(fd)
        os.unlink(probe)
    except OSError as error:
        raise ValueError(
            f"out: cannot write in {str(folder)!r} ({error.strerror or error})"
        ) from None
    for stale in folder.glob(TEMP_PREFIX + "*"):
        stale.unlink(missing_ok=True)
    return folder


def write_files(
    folder: Path,
    writers: dict[str, Callable[[Path], object]],
    *,
    progress: Reporter | None = None,
    replaces: str | None = None,
) -> dict[str, Path]:
    """Write each file `name` of `writers` (`writer(path)` writes it) under `folder`: first
    all to temporary files there, then rename them into place together (under
    `COMMIT_LOCK`). On any failure, or a stop request before the renames, nothing in `folder`
    changes. `replaces`: a glob of earlier outputs that are removed unless written now."""
    temps = {}
    try:
        for name, write in writers.items():
            fd, temp = tempfile.mkstemp(dir=folder, prefix=TEMP_PREFIX, suffix="-" + name)
            os.close(fd)
            temps[name] = Path(temp)
            write(temps[name])
            os.chmod(temps[name], FILE_MODE)
        with COMMIT_LOCK:
            if progress is not None:
                progress.check()
            for name, temp in temps.items():
                os.replace(temp, folder / name)
            for old in folder.glob(replaces) if replaces else ():
                if old.name not in writers:
                    old.unlink()
    finally:
        for temp in temps.values():
            temp.unlink(missing_ok=True)
    return {name: folder / name for name in writers}


def output_writers(ds: xr.Dataset, progress: Reporter | None = None) -> dict[str, Callable]:
    """The writers (`write_files`) of `results.nc`, `curves.png`, `summary.txt` and
    `summary.csv` of `ds`; prints the summary table (through `progress` when given)."""
    table = results.format_summary(results.summarize(ds))
    if progress is None:
        print(table, flush=True)
    else:
        progress.line(table)
    head = (
        f"{ds.attrs['experiment']}: {ds.sizes['run']} runs x {ds.sizes['step']} steps, "
        f"seed {ds.attrs['seed']}\n"
    )
    return {
        "results.nc": lambda path: results.save(ds, path),
        "curves.png": lambda path: plots.plot_learning_curves(ds, path),
        "summary.txt": lambda path: path.write_text(head + table + "\n"),
        "summary.csv": lambda path: path.write_text(results.format_csv([ds])),
    }


def write_results(ds: xr.Dataset, out: Path, progress: Reporter | None = None) -> dict[str, Path]:
    """Write the outputs of `ds` (`output_writers`) under `out/<experiment>`, all or none."""
    folder = prepare_folder(Path(out) / ds.attrs["experiment"])
    return write_files(folder, output_writers(ds, progress), progress=progress)
