"""Neutral-state baseline: accumulation, files, and normalisation against the population reference."""

import math

import numpy as np
import pytest

from common.messages import OperatorBaseline
from services.estimator.baseline import (
    MIN_WINDOWS,
    BaselineAccumulator,
    BaselineError,
    FeatureNormalizer,
    NeutralReference,
    load_baseline,
    save_baseline,
)
from services.estimator.motion import MOTION_FEATURE_NAMES
from services.estimator.physio import PHYSIO_FEATURE_NAMES

HR = PHYSIO_FEATURE_NAMES.index("hr_mean_bpm")
RMSSD = PHYSIO_FEATURE_NAMES.index("rmssd_ms")
COVERAGE = PHYSIO_FEATURE_NAMES.index("coverage")


def _baseline(operator: str, hr: float, rmssd: float, face: float, windows: int = 50) -> OperatorBaseline:
    acc = BaselineAccumulator(backbone="FerBackbone")
    rng = np.random.default_rng(0)
    for _ in range(windows):
        x = np.ones(len(PHYSIO_FEATURE_NAMES))
        x[HR], x[RMSSD] = hr + rng.normal(0, 1), rmssd + rng.normal(0, 1)
        acc.add_physio(x, np.ones_like(x, bool))
        acc.add_motion(np.full(len(MOTION_FEATURE_NAMES), 2.0), np.ones(len(MOTION_FEATURE_NAMES), bool))
        acc.add_face(np.full(4, face))
    return acc.result(operator, 60.0, t_ns=1)


def test_accumulator_means_only_observed_windows_and_needs_enough_of_them():
    acc = BaselineAccumulator()
    x = np.zeros(len(PHYSIO_FEATURE_NAMES))
    mask = np.zeros(len(PHYSIO_FEATURE_NAMES), bool)
    mask[HR] = True
    for i in range(MIN_WINDOWS):
        x[HR] = 60 + i % 2 * 10  # mean 65
        acc.add_physio(x, mask)
    x[HR], mask[:] = np.nan, True  # a NaN never enters a mean, whatever its mask says
    acc.add_physio(x, mask)
    b = acc.result("p1", 30.0, t_ns=5)
    assert b.physio == {"hr_mean_bpm": pytest.approx(65.0)}  # RMSSD etc. seen once only (NaN) → absent
    assert b.face == [] and b.windows["physio"] == MIN_WINDOWS + 1


def test_baseline_file_round_trips_and_bad_files_are_refused(tmp_path):
    b = _baseline("p7", 90.0, 25.0, 0.3)
    save_baseline(b, tmp_path / "b.json")
    assert load_baseline(tmp_path / "b.json") == b
    (tmp_path / "bad.json").write_text((tmp_path / "b.json").read_text().replace('"hr_mean_bpm"', '"heart"'))
    with pytest.raises(BaselineError, match="unknown feature names"):
        load_baseline(tmp_path / "bad.json")
    with pytest.raises(BaselineError, match="no such file"):
        load_baseline(tmp_path / "none.json")


def test_high_resting_hr_is_moved_to_the_population_rest_and_hrv_is_scaled():
    reference = NeutralReference.from_baselines([_baseline("a", 70.0, 40.0, 0.0), _baseline("b", 74.0, 50.0, 0.2)])
    assert reference.physio["hr_mean_bpm"] == pytest.approx(72.0, abs=0.5)
    person = _baseline("p9", 95.0, 22.5, 0.6)
    n = FeatureNormalizer(person, reference)
    x = np.ones(len(PHYSIO_FEATURE_NAMES), np.float32)
    x[HR], x[RMSSD], x[COVERAGE] = 95.0, 22.5, 0.9
    y = n.physio(x)
    assert y[HR] == pytest.approx(reference.physio["hr_mean_bpm"], abs=0.5)  # their rest reads as rest
    assert y[RMSSD] == pytest.approx(reference.physio["rmssd_ms"], rel=0.05)
    assert y[COVERAGE] == pytest.approx(0.9)  # quality features are never touched
    face = n.face(np.full(4, 0.6, np.float32))
    assert np.allclose(face, reference.face, atol=0.05)
    assert n.applied == {"physio": True, "motion": True, "face": True}  # tremor power has both values


def test_face_is_left_alone_when_the_backbones_differ():
    reference = NeutralReference.from_baselines([_baseline("a", 70.0, 40.0, 0.0)])
    person = _baseline("p", 80.0, 40.0, 0.5)
    other = OperatorBaseline(**{f: getattr(person, f) for f in person.__struct_fields__} | {"backbone": "Hse"})
    n = FeatureNormalizer(other, reference)
    assert not n.applied["face"]
    assert np.array_equal(n.face(np.ones(4, np.float32)), np.ones(4, np.float32))
    assert math.isclose(float(n.physio(np.full(16, 80.0, np.float32))[HR]), 70.0, abs_tol=1.0)
