"""The dynamics term of the likelihood: log T_c(s'_i | s_i, a_i) of every observed move equals
the dense truncated transition tensor's entry, and moves out of a band get the floor."""

from __future__ import annotations

import numpy as np
import pytest

from cbnirl.models.mdp import LOG_VIOLATION, dense_transitions, observed_transition_logp


@pytest.mark.parametrize("p", [1.0, 0.8])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_dense_transitions(p: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_states, n_actions, n_obs = 15, 4, 20
    # Other states in the real slots (an observed move is a move), the state itself padded.
    own = np.arange(n_states)[:, None]
    nb = (own + rng.integers(1, n_states, (n_states, n_actions))) % n_states
    nb[:, -1] = own[:, 0]
    nb = nb.astype(np.int32)
    obs_s = rng.integers(0, n_states, n_obs)
    obs_a = rng.integers(0, n_actions - 1, n_obs)
    masks = rng.random((4, n_states)) < 0.6
    masks[0] = True
    got = observed_transition_logp(nb, obs_s, obs_a, p, masks)
    assert got.shape == (4, n_obs)
    for c, mask in enumerate(masks):
        dense = dense_transitions(nb, p, mask)
        prob = dense[obs_s, obs_a, nb[obs_s, obs_a]]
        want = np.where(prob > 0, np.log(np.maximum(prob, 1e-300)), LOG_VIOLATION)
        np.testing.assert_allclose(got[c], np.maximum(want, LOG_VIOLATION), rtol=1e-5, atol=1e-6)


def test_moves_out_of_the_band_are_floored_and_row_zero_is_free() -> None:
    nb = np.array([[1, 2], [2, 0], [0, 1]], np.int32)
    masks = np.array([[True, True, True], [True, False, True]])
    got = observed_transition_logp(nb, np.array([0, 1]), np.array([0, 0]), 1.0, masks)
    np.testing.assert_array_equal(got[0], [0.0, 0.0])
    assert got[1, 0] == LOG_VIOLATION  # 0 -> 1 enters a state outside the band
    assert got[1, 1] == 0.0  # 1 -> 2 leaves a bad state for a good one: allowed
