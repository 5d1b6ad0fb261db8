"""Where the ⊥ weight goes (docs/model.md §1.3): for a ⊥-enabled imitator, the final
`w_s(⊥)` of its first run drawn on the map (`none_map_<agent>.png`), from the record a run
keeps beside the agent's part (`<agent>.none.npz`): the pieces of `parts.NONE_MAP`, an
artefact of `reproduce` and `study` (`parts.ARTEFACTS`).
"""

from pathlib import Path

import numpy as np

from ppl_imitation.study import gridplot
from ppl_imitation.study.experiments import ResolvedAgent

NONE_MAP_RECORD = ("mentor_counts", "weights")  # of `agent.internals`, for the ⊥ map
NONE_MAP_SUFFIX = ".none.npz"  # beside an agent's part: its first run's NONE_MAP_RECORD


def none_enabled(agent: ResolvedAgent) -> bool:
    """Whether the agent has the ⊥ option (and so a ⊥ map)."""
    return bool(agent.settings.get("none_of_the_above"))


def none_map_record(internals: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """What a run keeps for the ⊥ map: the `NONE_MAP_RECORD` of the first of its runs
    (`internals`: `agent.internals` after the last step, arrays `[runs, ...]`)."""
    return {k: internals[k][0] for k in NONE_MAP_RECORD}


def none_map_writer(resolved: ResolvedAgent, record: Path, *, steps: int, run: int):
    """The writer of `none_map_<agent>.png` (`none_weight_map`) from the ⊥-map record of a
    part (`NONE_MAP_SUFFIX`: run `run`'s `NONE_MAP_RECORD` after `steps` steps)."""
    with np.load(record) as arrays:
        first = dict(arrays)
    return lambda path: none_weight_map(resolved, first, run=run, steps=steps, path=path)


def none_weight_map(
    resolved: ResolvedAgent,
    internals: dict[str, np.ndarray],
    *,
    steps: int,
    path: Path,
    run: int = 0,
) -> np.ndarray:
    """Where the ⊥ weight goes (docs/model.md): the final `w_s(⊥)` of one run of the agent
    (a ⊥-enabled imitator; `internals`: its `agent.internals` record after `steps`
    steps of run `run`, at least `mentor_counts [J, S, T]` and `weights [S, A + 1]`),
    averaged per cell over its states weighted by the mentor's visits, drawn on the map.
    Returns the `[height, width]` map."""
    learner = resolved.learner_domain()
    if learner.grid is None:
        raise ValueError(f"experiment: {resolved.experiment!r} has no grid domain to draw on")
    visits = np.asarray(internals["mentor_counts"]).sum((0, -1))
    none_weight = np.asarray(internals["weights"])[:, -1]
    values = gridplot.cell_map(learner, none_weight, visits)
    gridplot.plot_cell_map(
        learner,
        values,
        path,
        title=f"{resolved.experiment}, {resolved.label}: final P(mentor action = ⊥), run {run}, "
        f"{steps} steps "
        "(mean over each cell's states, weighted by mentor visits)",
        label="w(⊥)",
    )
    return values
