"""The saved parts of a run (`reproduce`, `study`): each agent's results on its runs, in the
format `merge` reads and recording every option that can change them (`part_attrs`), checked
against a run made now before it is kept (`check_part`), and beside it the records of the
agent's artefacts (`Artefact`, `ARTEFACTS`: its extra outputs, today the ⊥ map), so that a
resumed run draws them without rerunning anything. `Parts` is the `parts/` folder of one
`reproduce` run; `study` names its parts by run slice and shares the rest.
"""

import json
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import xarray as xr

from ppl_imitation.study import results
from ppl_imitation.study.experiments import Experiment, ResolvedAgent
from ppl_imitation.study.none_map import (
    NONE_MAP_SUFFIX,
    none_enabled,
    none_map_record,
    none_map_writer,
)
from ppl_imitation.study.outputs import prepare_folder, write_files

PARTS = "parts"  # the folder of finished agents' results, inside the output folder


def _part_config(config: dict, name: str) -> dict:
    """`config` with the per-agent entries of agent `name` only."""
    return config | {key: {name: config[key][name]} for key in results.MERGED_CONFIG_KEYS}


def _flat(value, key: str = "") -> dict:
    """Nested dicts as one dict with dotted keys (`agents.EGBI.epsilon`)."""
    if not isinstance(value, dict):
        return {key: value}
    return {
        flat_key: item
        for name, inner in value.items()
        for flat_key, item in _flat(inner, f"{key}.{name}" if key else name).items()
    }


def _made_with(attrs: dict, runs) -> dict:
    """What a part was made with (or one made now would be), flat (`_flat`): its
    configuration, the attributes that must match (`results.MATCHING_ATTRS`, the package
    `versions` one by one) and its run indices."""
    made = json.loads(attrs["config"]) | {
        what: results.plain_attr(attrs.get(what)) for what in results.MATCHING_ATTRS
    }
    made["versions"] = json.loads(made["versions"])
    made["run indices"] = results.format_ranges(np.asarray(runs))
    return _flat(made)


def part_attrs(experiment: Experiment, name: str, config: dict, seed: int) -> dict:
    """The attributes of a part of agent `name` (of an experiment whose configuration is
    `config`, `experiment_config`) made now."""
    return results.dataset_attrs(
        experiment=experiment.name,
        domain=experiment.domain,
        seed=seed,
        config=_part_config(config, name),
    )


def check_part(path: Path, expected: dict, runs: range) -> xr.Dataset:
    """The part at `path`, checked against the attributes `expected` of a part made now
    (`part_attrs`) and its runs against `runs`. ValueError if it was made with other options
    (naming them, with both values)."""
    part = results.load(path)
    was = _made_with(part.attrs, part["run"].values)
    now = _made_with(expected, runs)
    differ = [key for key in sorted(was.keys() | now.keys()) if was.get(key) != now.get(key)]
    if differ:
        shown = differ[:3]
        more = f" (and {len(differ) - 3} more)" if len(differ) > 3 else ""
        raise ValueError(
            f"resume: {str(path)!r} was made with "
            + " and ".join(f"{key}={was.get(key)!r}" for key in shown)
            + ", this run has "
            + " and ".join(f"{key}={now.get(key)!r}" for key in shown)
            + f"{more}; resume with the same options, or delete that file to recompute it"
        )
    return part


def part_dataset(expected: dict, name: str, rewards: np.ndarray, runs: range) -> xr.Dataset:
    """Agent `name`'s part: its `rewards` on runs `runs`, made as the attributes `expected`
    of a part made now (`part_attrs`) say."""
    return results.make_dataset(
        {name: rewards},
        experiment=expected["experiment"],
        domain=expected["domain"],
        seed=expected["seed"],
        config=json.loads(expected["config"]),
        runs=runs,
    )


class Artefact(NamedTuple):
    """An extra output of the agents it applies to, drawn from a record that their run keeps
    beside its part, so that nothing is rerun (a resumed run draws it from the file).
    `reproduce` and `study` give each agent every artefact of `ARTEFACTS` that applies."""

    suffix: str  # of the record's file (`np.savez`) beside a part `<agent>.nc`: `<agent><suffix>`
    applies: Callable[[ResolvedAgent], bool]  # whether an agent has it
    # What to keep of `agent.internals` after the run's last step (arrays `[runs, ...]`):
    record: Callable[[dict], dict[str, np.ndarray]]
    # `(resolved, record file, run=, steps=)`: the output's writer (`outputs.write_files`):
    writer: Callable[..., Callable[[Path], object]]
    output: str  # the output's name in the output folder, `{}` standing for the agent

    def path(self, part: Path) -> Path:
        """The record's file beside the part at `part`."""
        return part.with_name(part.name.removesuffix(".nc") + self.suffix)


NONE_MAP = Artefact(
    NONE_MAP_SUFFIX, none_enabled, none_map_record, none_map_writer, "none_map_{}.png"
)
ARTEFACTS = (NONE_MAP,)  # every agent's extra outputs
ARTEFACT_OUTPUTS = tuple(artefact.output.format("*") for artefact in ARTEFACTS)  # as globs


def artefacts(resolved: ResolvedAgent) -> tuple[Artefact, ...]:
    """The artefacts of `ARTEFACTS` that apply to the agent."""
    return tuple(artefact for artefact in ARTEFACTS if artefact.applies(resolved))


def artefact_writers(resolved: ResolvedAgent, part: Path, *, run: int, steps: int) -> dict:
    """The writers (`outputs.write_files`) of the outputs of the agent's artefacts, from the
    records beside its part at `part` (of run `run`, after `steps` steps)."""
    return {
        artefact.output.format(resolved.label): artefact.writer(
            resolved, artefact.path(part), run=run, steps=steps
        )
        for artefact in artefacts(resolved)
    }


def check_records(part: Path, kept: tuple[Artefact, ...]) -> None:
    """ValueError naming the first artefact of `kept` whose record is missing beside the part
    at `part` (a part is kept on resume only with the records its outputs are drawn from)."""
    for artefact in kept:
        if not artefact.path(part).is_file():
            raise ValueError(
                f"resume: {str(part)!r} has no {artefact.suffix} beside it; delete it to "
                "recompute it"
            )


def save_part(path: Path, part: xr.Dataset, records: dict[Artefact, dict]) -> None:
    """Write `part` at `path` and the artefacts' `records` beside it, all or none
    (`outputs.write_files`)."""
    files = {path.name: lambda p: results.save(part, p)}
    for artefact, record in records.items():
        files[artefact.path(path).name] = lambda p, record=record: save_arrays(p, record)
    write_files(path.parent, files)


def save_arrays(path: Path, arrays: dict[str, np.ndarray]) -> None:
    with open(path, "wb") as file:  # a file, so that NumPy adds no suffix to the name
        np.savez(file, **arrays)


class Parts(NamedTuple):
    """The `parts/` folder of a run (`reproduce`) of the agents `resolved`: each finished
    agent's results (`<agent>.nc`, the format `merge` reads, made as `expected[agent]` says,
    `part_attrs`, on runs `runs`) and its artefacts' records, so that an interrupted run
    continues where it stopped."""

    folder: Path
    resolved: dict[str, ResolvedAgent]
    expected: dict[str, dict]
    runs: range

    def path(self, name: str) -> Path:
        return self.folder / f"{name}.nc"

    def load(self, resume: bool) -> dict[str, xr.Dataset]:
        """The finished parts of this run's agents that it continues from (`resume`), each
        checked (`check_part`; parts of other agents are left alone), then the folder made
        ready (`outputs.prepare_folder`). ValueError if parts of this run's agents are there
        without `resume`, or one was made with other options or lacks an artefact's record."""
        found = [self.path(name) for name in self.expected if self.path(name).is_file()]
        if not resume and found:
            raise ValueError(
                f"out: {str(self.folder)!r} holds finished agents of an interrupted run "
                f"({', '.join(path.stem for path in found)}); continue it with --resume, or "
                "delete those files to start again"
            )
        kept = {path.stem: check_part(path, self.expected[path.stem], self.runs) for path in found}
        for name in kept:
            check_records(self.path(name), artefacts(self.resolved[name]))
        prepare_folder(self.folder)
        return kept

    def save(self, name: str, rewards: np.ndarray, records: dict) -> xr.Dataset:
        """Agent `name`'s part of `rewards`, saved with its artefacts' `records`."""
        part = part_dataset(self.expected[name], name, rewards, self.runs)
        save_part(self.path(name), part, records)
        return part

    def remove(self) -> list[str]:
        """Remove this run's parts (its outputs are written), and the folder if nothing else
        is left; the names of the files left (of agents not in this run)."""
        for name in self.expected:
            self.path(name).unlink(missing_ok=True)
            for artefact in ARTEFACTS:
                artefact.path(self.path(name)).unlink(missing_ok=True)
        unused = sorted(path.name for path in self.folder.iterdir())
        if not unused:
            self.folder.rmdir()
        return unused
