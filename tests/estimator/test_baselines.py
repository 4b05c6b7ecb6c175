"""The comparison table's baselines are scored by the same code, on the same held-out windows, as the fusion."""

from __future__ import annotations

import numpy as np

from common.labels import AFFECT_STATES
from services.estimator.baselines import compare, face_only, physio_only
from services.estimator.training.synthetic import synthetic_dataset


def test_every_method_is_scored_on_the_same_held_out_windows_and_fusion_beats_the_prior():
    ds = synthetic_dataset(8, np.random.default_rng(0))
    result = compare(ds, seed=1, epochs=3)
    assert set(result["methods"]) == {"fusion", "physio_only", "face_only", "prior"}
    assert len({m["n"] for m in result["methods"].values()}) == 1 == len({result["windows"]})
    assert result["methods"]["fusion"]["weighted_f1"] > result["methods"]["prior"]["weighted_f1"]


def test_physio_only_hides_the_other_tokens_and_face_only_reads_happiness():
    ds = synthetic_dataset(2, np.random.default_rng(1))
    p = physio_only(ds)
    assert not p.face_available.any() and not p.motion_mask.any() and (p.physio_mask == ds.physio_mask).all()
    face = ds.face.copy()
    face[:, -1] = 0.9
    happy = face_only(type(ds)(**{**ds.__dict__, "face": face, "face_available": np.ones(len(ds), bool)}))
    assert (happy == AFFECT_STATES.index("happy")).all()
