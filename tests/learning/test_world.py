"""The world a run steps in (`ppl_imitation.learning.world`): a mentor is refused unless its moves
are
moves between the learner's slots. Runs beside mentors (their paired draws, any number of
them, what the learner observes of them) are tested through the harness in
`tests/learning/test_harness.py` and the Gymnasium env in `tests/learning/test_gym.py`."""

import numpy as np
import pytest

from ppl_imitation.learning import domains, world


def test_a_mentor_whose_successors_are_not_learner_slots_is_refused():
    learner = domains.make_domain("flagworld")
    mentor = domains.make_domain("flagworld")
    other = mentor._replace(name="shifted", succ=np.roll(mentor.succ, 1, axis=0))
    with pytest.raises(ValueError, match="mentor domain 'shifted': its successor"):
        world.make_world(learner, other)
