"""EGNBI (`agents/implicit_imitation.py`): lockstep with the NumPy reference, one mentor only."""

import jax
import pytest

from ppl_imitation.learning import agents, domains, harness
from tests.learning.agents.lockstep import check_lockstep


@pytest.mark.parametrize(
    "agent_name, domain_name, settings",
    [
        ("EGNBI", "chain", {}),
        ("EGNBI", "nosouth", {}),
        pytest.param("EGNBI", "flagworld", {}, marks=pytest.mark.slow),
    ],
)
def test_agent_matches_numpy_reference_in_lockstep(agent_name, domain_name, settings):
    check_lockstep(agent_name, domain_name, settings)


def test_imitators_reject_several_mentors():
    chain = domains.make_domain("chain")
    with pytest.raises(ValueError, match="models one mentor"):
        harness.run(jax.random.key(0), agents.make_agent("EGNBI", chain), chain, [chain] * 2, 5)
