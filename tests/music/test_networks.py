"""The ensembles on sessions of their own: madmom's predictions to the bit, with any number of threads; threads per
worker."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from choreo.dataset.music.networks import ensembles, threads_for


@pytest.mark.parametrize(
    "workers, cores, threads",
    [(1, 2, 2), (2, 2, 1), (3, 2, 1), (1, 1, 1), (1, 16, 16), (4, 16, 4), (3, 16, 5)],
)
def test_threads_for(workers, cores, threads):
    """Two workers on two cores never ask for four threads; one upload gets both."""
    assert threads_for(workers, cores) == threads


def test_threads_for_refuses_no_workers():
    with pytest.raises(ValueError, match="workers must be at least 1"):
        threads_for(0, 2)


@pytest.mark.parametrize("which, n_features", [("beat", 266), ("onset", 266), ("downbeat", 314)])
def test_ensemble_equals_madmom(which, n_features):
    from madmom.ml.nn import NeuralNetworkEnsemble
    from madmom.models import BEATS_BLSTM, DOWNBEATS_BLSTM, ONSETS_BRNN

    files = {"beat": BEATS_BLSTM, "onset": ONSETS_BRNN, "downbeat": DOWNBEATS_BLSTM}[which]
    x = np.random.default_rng(1).random((300, n_features), dtype=np.float32)
    want = np.asarray(NeuralNetworkEnsemble.load(files, intra_op_num_threads=1)(x))
    ens = getattr(ensembles(), which)
    assert len(ens.members) == 8
    np.testing.assert_array_equal(ens(x), want)
    with ThreadPoolExecutor(2) as pool:
        np.testing.assert_array_equal(ens(x, pool), want)
    assert want.shape == ((300,) if which != "downbeat" else (300, 3))


def test_members_are_stateless_between_calls():
    """madmom's runtime carries a member's state from call to call unless reset; these start from zero each time,
    so a track's activations do not depend on the track computed before it."""
    ens = ensembles().beat
    x = np.random.default_rng(2).random((200, 266), dtype=np.float32)
    first = ens(x)
    ens(np.ones((50, 266), np.float32))
    np.testing.assert_array_equal(ens(x), first)
