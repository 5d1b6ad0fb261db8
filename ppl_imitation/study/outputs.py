"""Output files that are never half-written, and the files of one results dataset.

`prepare_folder` checks (or makes) a folder before any compute; `folder_lock` holds it for
one command, so that a second command writing there refuses at once; `write_files` writes
files to temporary files beside their targets and renames them into place together, so a
folder holds one complete set of outputs or the previous one (docs/protocol.md).
`sigterm_as_interrupt` makes SIGTERM stop a command as Ctrl-C does (`exit_status`).
`output_writers` are the writers of a dataset's outputs (`results.nc`, `curves.png`,
`summary.txt`, `summary.csv`).
"""

import contextlib
import json
import os
import signal
import socket
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Protocol

import xarray as xr

from ppl_imitation.study import plots, results

TEMP_PREFIX = ".ppl-tmp-"  # temporary files in an output folder, renamed into place when done
# Held while outputs are renamed into place; `ppl-imitation` takes it before exiting on Ctrl-C.
COMMIT_LOCK = threading.Lock()
_UMASK = os.umask(0o022)
os.umask(_UMASK)
FILE_MODE = 0o666 & ~_UMASK  # what open() would give (mkstemp's files are 0o600)
LOCK_NAME = ".ppl-imitation.lock"  # in a folder held by a command: `{"pid": ..., "host": ...}`
_HELD: set[Path] = set()  # the lock files this process holds (`release_locks`)


class Terminated(KeyboardInterrupt):
    """SIGTERM (what batch schedulers send), raised in the main thread under
    `sigterm_as_interrupt` and handled as Ctrl-C is (exit status 143)."""


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While the block runs, SIGTERM raises `Terminated` in the main thread."""

    def terminate(signum, frame):
        raise Terminated

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def exit_status(interrupt: KeyboardInterrupt) -> int:
    """128 + the signal's number, as a shell reports a process ended by it."""
    return 128 + (signal.SIGTERM if isinstance(interrupt, Terminated) else signal.SIGINT)


def one_line(error: BaseException) -> str:
    """An error's message on one line (its type's name when it has none): what a command
    prints for a failure a user caused."""
    return " ".join(str(error).split()) or type(error).__name__


class Reporter(Protocol):
    """What writing outputs reports to (`reproduce.Progress` is one): `line` shows a line,
    `check` raises KeyboardInterrupt when a stop was requested."""

    def line(self, text: str) -> None: ...

    def check(self) -> None: ...


def prepare_folder(folder: Path) -> Path:
    """Make `folder` (and its parents) and check that files can be written in it; remove
    temporary files that an earlier, killed run left. ValueError if it cannot be written, or
    if a running command holds it (`folder_lock`)."""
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
    lock = folder / LOCK_NAME
    holder = _holder(lock)
    if holder is not None:
        pid, host = holder["pid"], holder["host"]
        hint = "" if host == socket.gethostname() else f" (if it has ended, delete {str(lock)!r})"
        raise ValueError(
            f"out: {str(folder)!r} is in use by another ppl-imitation command (pid {pid} on "
            f"{host}){hint}; wait for it to end, or write elsewhere (--out)"
        )
    for stale in folder.glob(TEMP_PREFIX + "*"):
        stale.unlink(missing_ok=True)
    return folder


def _holder(lock: Path) -> dict | None:
    """The `{"pid", "host"}` of the command holding `lock`; None when there is no lock file,
    or its process is no longer running on this host (a stale lock, removed here). A lock
    that cannot be read, or of another host, is held."""
    try:
        holder = json.loads(lock.read_text())
        pid, host = int(holder["pid"]), str(holder["host"])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, TypeError, KeyError):
        return {"pid": "unknown", "host": "unknown"}
    if host == socket.gethostname():
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            lock.unlink(missing_ok=True)
            return None
        except PermissionError:  # another user's process
            pass
    return {"pid": pid, "host": host}


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[Path]:
    """Hold `folder` (made and checked by `prepare_folder`) while the block runs: a lock file
    created atomically in it names this process, so that `prepare_folder` (and so a second
    `folder_lock`) of another command refuses the folder with one line naming the holder.
    A stale lock (its process has ended) is taken over. The lock is removed when the block
    ends, however it ends (or by `release_locks`). Yields the folder."""
    folder = prepare_folder(folder)
    lock = folder / LOCK_NAME
    while True:
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)
            break
        except FileExistsError:  # taken since `prepare_folder` looked
            prepare_folder(folder)  # refuses it, or removes it if stale
    with os.fdopen(fd, "w") as file:
        json.dump({"pid": os.getpid(), "host": socket.gethostname()}, file)
    _HELD.add(lock)
    try:
        yield folder
    finally:
        _HELD.discard(lock)
        lock.unlink(missing_ok=True)


def release_locks() -> None:
    """Remove the lock files of every `folder_lock` this process holds (what `cli` does
    before it exits at once on Ctrl-C, when the worker holding them may not end)."""
    for lock in list(_HELD):
        _HELD.discard(lock)
        lock.unlink(missing_ok=True)


def write_files(
    folder: Path,
    writers: dict[str, Callable[[Path], object]],
    *,
    progress: Reporter | None = None,
    replaces: tuple[str, ...] = (),
) -> dict[str, Path]:
    """Write each file `name` of `writers` (`writer(path)` writes it) under `folder`: first
    all to temporary files there, then rename them into place together (under
    `COMMIT_LOCK`). On any failure, or a stop request before the renames, nothing in `folder`
    changes. `replaces`: globs of earlier outputs that are removed unless written now."""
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
            for old in (old for glob in replaces for old in folder.glob(glob)):
                if old.name not in writers:
                    old.unlink()
    finally:
        for temp in temps.values():
            temp.unlink(missing_ok=True)
    return {name: folder / name for name in writers}


def summary_title(ds: xr.Dataset) -> str:
    """The first line of `summary.txt`: experiment, sizes and seed of `ds`."""
    return (
        f"{ds.attrs['experiment']}: {ds.sizes['run']} runs x {ds.sizes['step']} steps, "
        f"seed {ds.attrs['seed']}\n"
    )


def output_writers(ds: xr.Dataset, progress: Reporter | None = None) -> dict[str, Callable]:
    """The writers (`write_files`) of `results.nc`, `curves.png`, `summary.txt` and
    `summary.csv` of `ds`; prints the summary table (through `progress` when given)."""
    table = results.format_summary(results.summarize(ds))
    if progress is None:
        print(table, flush=True)
    else:
        progress.line(table)
    return {
        "results.nc": lambda path: results.save(ds, path),
        "curves.png": lambda path: plots.plot_learning_curves(ds, path),
        "summary.txt": lambda path: path.write_text(summary_title(ds) + table + "\n"),
        "summary.csv": lambda path: path.write_text(results.format_csv([ds])),
    }


def write_results(ds: xr.Dataset, out: Path, progress: Reporter | None = None) -> dict[str, Path]:
    """Write the outputs of `ds` (`output_writers`) under `out/<experiment>`, all or none,
    holding that folder (`folder_lock`)."""
    with folder_lock(Path(out) / ds.attrs["experiment"]) as folder:
        return write_files(folder, output_writers(ds, progress), progress=progress)
