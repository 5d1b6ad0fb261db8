"""The Oracle (`agents/oracle.py`): lockstep with the NumPy reference."""

import pytest

from tests.learning.agents.lockstep import check_lockstep


@pytest.mark.parametrize("domain_name", ["chain", "loop", "flagworld"])
@pytest.mark.parametrize("agent_name", ["Oracle"])
def test_agent_matches_numpy_reference_in_lockstep(domain_name, agent_name):
    check_lockstep(agent_name, domain_name, {})
