"""People from detections: the simulated detector's error model, and the tracker that turns its frames into the
crowd a policy needs (ids, velocities, births, deaths)."""
import numpy as np
import pytest

from crowd_sim_node import SimConfig
from crowd_sim_node.detections import DetectorConfig, detect
from sg_dqn_nav.tracking import PeopleTracker, TrackerConfig, TrackingStats

DT = 0.25


def walkers(t: float) -> np.ndarray:
    """Two people crossing at constant velocity, (2, 5) at time t."""
    return np.array([[-3.0 + 1.0 * t, 0.0, 1.0, 0.0, 0.3], [2.0, -2.0 + 0.5 * t, 0.0, 0.5, 0.3]])


def test_the_detector_misses_adds_and_blurs_as_configured():
    rng = np.random.default_rng(0)
    humans = np.column_stack([np.arange(50.0), np.zeros(50), np.zeros((50, 2)), np.full(50, 0.3)])
    frames = [detect(humans, (0.0, 0.0), DetectorConfig(noise_std=0.05, miss_rate=0.2), rng) for _ in range(200)]
    assert np.mean([len(f) for f in frames]) == pytest.approx(40, rel=0.03)  # 20 % missed
    errors = np.concatenate([np.abs(f[:, 1]) for f in frames])  # the true y is 0
    assert np.std(np.concatenate([f[:, 1] for f in frames])) == pytest.approx(0.05, rel=0.05) and errors.max() < 0.4
    fp = [detect(np.zeros((0, 5)), (1.0, 2.0), DetectorConfig(miss_rate=0.0, false_positive_rate=2.0), rng)
          for _ in range(500)]
    assert np.mean([len(f) for f in fp]) == pytest.approx(2.0, rel=0.1)
    assert max(np.linalg.norm(f - [1.0, 2.0], axis=1).max() for f in fp if len(f)) <= 5.0
    with pytest.raises(ValueError, match="miss_rate"):
        DetectorConfig(miss_rate=1.0)


def test_clean_detections_give_each_person_one_id_and_their_velocity():
    tracker = PeopleTracker()
    rng = np.random.default_rng(1)
    for k in range(40):
        z = walkers(k * DT)[:, 0:2][rng.permutation(2)]  # no order to rely on
        humans, ids = tracker.update(z, 0.0 if k == 0 else DT)
    assert len(humans) == 2 and len(set(ids.tolist())) == 2
    order = np.argsort(humans[:, 0])
    np.testing.assert_allclose(humans[order, 0:4], walkers(39 * DT)[np.argsort(walkers(39 * DT)[:, 0]), 0:4],
                               atol=0.02)
    assert (humans[:, 4] == TrackerConfig().radius).all()


def test_a_track_is_confirmed_after_its_hits_coasts_through_misses_and_dies_after_max_misses():
    cfg = TrackerConfig(confirm_hits=2, max_misses=3)
    tracker = PeopleTracker(cfg)
    assert len(tracker.update(np.array([[0.0, 0.0]]), 0.0)[0]) == 0  # tentative
    humans, ids = tracker.update(np.array([[0.25, 0.0]]), DT)
    assert len(humans) == 1
    first = int(ids[0])
    for _ in range(3):  # missed three times: still reported, moving on its estimate
        humans, ids = tracker.update(np.zeros((0, 2)), DT)
        assert list(ids) == [first]
    assert humans[0, 0] > 0.25
    assert len(tracker.update(np.zeros((0, 2)), DT)[0]) == 0  # the fourth miss drops it
    # a single false positive never shows
    assert len(tracker.update(np.array([[5.0, 5.0]]), DT)[0]) == 0
    assert len(tracker.update(np.zeros((0, 2)), DT)[0]) == 0


def test_noisy_detections_are_tracked_within_their_noise_with_few_id_switches():
    tracker, stats = PeopleTracker(), TrackingStats()
    rng = np.random.default_rng(2)
    cfg = DetectorConfig(noise_std=0.05, miss_rate=0.1, false_positive_rate=0.2)
    for k in range(60):
        truth = walkers(k * DT)
        humans, ids = tracker.update(detect(truth, (0.0, -4.0), cfg, rng), 0.0 if k == 0 else DT)
        stats.add(truth, humans, ids)
    s = stats.summary()
    raw_error = 0.05 * np.sqrt(np.pi / 2)  # the mean distance of a raw detection from the truth
    assert s["position_error_m"] < raw_error and s["matched_share"] > 0.9 and s["id_switches"] <= 1


def test_bad_detections_are_refused():
    tracker = PeopleTracker()
    with pytest.raises(ValueError, match="NaN"):
        tracker.update(np.array([[np.nan, 0.0]]), DT)
    with pytest.raises(ValueError, match="dt"):
        tracker.update(np.zeros((0, 2)), -1.0)


def test_evaluate_through_the_tracker_reports_how_well_it_followed():
    from sg_dqn_nav.evaluate import evaluate
    from sg_dqn_nav.methods import make_policy

    cfg = SimConfig.for_scenario("simple")
    metrics, _ = evaluate(make_policy("orca", cfg), cfg, cases=3, progress=False,
                          detections=DetectorConfig(noise_std=0.05, miss_rate=0.1))
    t = metrics["tracking"]
    assert 0 < t["position_error_m"] < 0.1 and t["matched_share"] > 0.8 and t["human_states"] > 0
    again, _ = evaluate(make_policy("orca", cfg), cfg, cases=3, progress=False,
                        detections=DetectorConfig(noise_std=0.05, miss_rate=0.1))
    again.pop("run_time_ms"), metrics.pop("run_time_ms")
    assert again == metrics  # the detection stream is seeded
