"""TruthStore: bounded, but the frames scoring needs (pinned, or named by a keep_truth
predicate when they come up for eviction) stay; it counts the frames asked for in vain."""

import numpy as np
import pytest

from synth.ground_truth import FrameTruth, TargetTruth, TruthStore, keep_truth


def _truth(i: int, image: bool = True) -> FrameTruth:
    return FrameTruth(
        T_world_robot=np.eye(4),
        T_world_cam=np.eye(4),
        target=TargetTruth(True, (float(i), 0.0), None, 0.0, 0.0, 1.0),
        target_position_world_m=(float(i), 0.0, 0.0),
        mask=np.ones((2, 2), bool) if image else None,
    )


def test_a_full_store_evicts_the_oldest_but_keeps_pinned_and_named_frames():
    store = TruthStore(max_frames=10, max_images=3)
    store.pin(("left", 2))  # pinned before it is stored
    named: set = set()
    with keep_truth(lambda key: key in named):
        for i in range(30):
            store.put(("left", i), _truth(i))
            if i == 12:
                named.add(("left", 5))  # named after it was stored, before its eviction
    kept = {i for i in range(30) if ("left", i) in store}
    # the newest 10, and the two scoring needs; nothing else (a brute-force check)
    assert kept == set(range(20, 30)) | {2, 5}
    assert len(store) == 12 and store.evicted == 30 - 12
    assert store.get(("left", 5)).target.center_px == (5.0, 0.0)
    assert store.get(("left", 2)).mask is None  # pinned frames keep no images
    # outside the block nothing is named: the next eviction drops what it would
    store.put(("left", 30), _truth(30))
    assert ("left", 20) not in store and ("left", 5) in store


def test_the_store_counts_distinct_frames_asked_for_without_truth():
    store = TruthStore(max_frames=4)
    for i in range(6):
        store.put(("right", i), _truth(i, image=False))
    assert store.missing == 0
    for key in [("right", 0), ("right", 1), ("right", 0), ("left", 3)]:
        with pytest.raises(KeyError, match="no truth"):
            store.get(key)
    store.get(("right", 5))
    assert store.missing == 3
