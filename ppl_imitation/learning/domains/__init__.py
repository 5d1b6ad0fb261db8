"""The domains of docs/domains.md §2, by name.

`make_domain(name, **params)` builds a `Domain` (see `base.py` for the slot conventions);
every reconstructed value is a keyword parameter with the documented value as default.
"""

import inspect
from collections.abc import Callable

from ppl_imitation.learning.domains.base import Domain, GridLayout, check_mentor, dense_transitions
from ppl_imitation.learning.domains.chain import make_chain
from ppl_imitation.learning.domains.flagworld import (
    make_flagworld,
    make_flagworld_diagonal,
    make_flagworld_moved_goal,
)
from ppl_imitation.learning.domains.loop import make_loop
from ppl_imitation.learning.domains.nosouth import make_nosouth
from ppl_imitation.learning.domains.tutoring import make_tutoring

__all__ = [
    "DOMAINS",
    "DOMAIN_NAMES",
    "Domain",
    "GridLayout",
    "check_mentor",
    "dense_transitions",
    "make_domain",
    "mentor_domain",
]

# The registry of domains: name -> maker (keyword parameters are the reconstructed choices).
DOMAINS: dict[str, Callable[..., Domain]] = {
    "loop": make_loop,
    "chain": make_chain,
    "flagworld": make_flagworld,
    "flagworld-moved-goal": make_flagworld_moved_goal,
    "flagworld-diagonal": make_flagworld_diagonal,
    "tutoring": make_tutoring,
    "nosouth": make_nosouth,
}

DOMAIN_NAMES: tuple[str, ...] = tuple(DOMAINS)


def _check_name(name: str) -> None:
    if name not in DOMAINS:
        raise ValueError(f"unknown domain {name!r}; valid choices: {', '.join(DOMAIN_NAMES)}")


def make_domain(name: str, **params) -> Domain:
    """Build the domain `name` with its keyword parameters (ValueError on unknown ones).

    Examples:
        >>> loop = make_domain("loop")
        >>> loop.probs.shape, loop.succ.shape, loop.start, loop.gamma
        ((9, 2, 9), (9, 9), 0, 0.95)
        >>> make_domain("flagworld", slip=0.1).prior.shape
        (264, 4, 9)
        >>> mentor_domain("flagworld-moved-goal")
        'flagworld'
    """
    _check_name(name)
    maker = DOMAINS[name]
    valid = tuple(inspect.signature(maker).parameters)
    for key in params:
        if key not in valid:
            raise ValueError(
                f"unknown parameter {key!r} for domain {name!r}; valid choices: {', '.join(valid)}"
            )
    return maker(**params)


def mentor_domain(name: str) -> str:
    """The domain the mentor acts in for the learner's domain `name`."""
    _check_name(name)
    return {"flagworld-moved-goal": "flagworld"}.get(name, name)
