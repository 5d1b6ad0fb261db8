"""EGBS, EGPS and EGBI (`agents/posterior_mean.py`): lockstep with the NumPy reference."""

import pytest

from tests.learning.agents.lockstep import check_lockstep


@pytest.mark.parametrize(
    "agent_name, domain_name, settings",
    [
        *(
            (name, domain, {})
            for name in ("EGBS", "EGPS")
            for domain in ("chain", "loop", "flagworld")
        ),
        ("EGBI", "chain", {}),
        ("EGBI", "loop", {"mentor_likelihood": "exact"}),
        # ⊥ (docs/model.md §1.3).
        ("EGBI", "loop", {"none_of_the_above": True, "mentor_likelihood": "exact"}),
    ],
)
def test_agent_matches_numpy_reference_in_lockstep(agent_name, domain_name, settings):
    check_lockstep(agent_name, domain_name, settings)
