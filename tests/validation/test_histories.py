"""The replay check's tolerance (`validation/histories.py`), by hand."""

import numpy as np

from validation.histories import REPLAY_ULPS, replay_tolerance

EPS = np.finfo(np.float32).eps


def test_the_tolerance_grows_with_the_mentor_transitions_at_each_state():
    mentor_counts = np.zeros((1, 3, 4))
    mentor_counts[0, 1] = [2, 0, 1, 0]  # 3 transitions seen at state 1
    weights = np.full((3, 5), 0.2)
    got = replay_tolerance(mentor_counts, weights)
    np.testing.assert_allclose(got[:, 0], REPLAY_ULPS * EPS * np.array([1, 4, 1]))
    assert np.broadcast_shapes(got.shape, weights.shape) == weights.shape


def test_two_mentors_add_up_at_a_state_of_their_joint_weights():
    mentor_counts = np.zeros((2, 3, 4))
    mentor_counts[0, 2, 0], mentor_counts[1, 2, 3] = 5, 7
    weights = np.full((3, 4, 4), 1 / 16)  # [S, A', A']
    got = replay_tolerance(mentor_counts, weights)
    assert got.shape == (3, 1, 1)
    np.testing.assert_allclose(got.ravel(), REPLAY_ULPS * EPS * np.array([1, 1, 13]))
