import numpy as np
import pytest

from depthnav.learn.metrics import best_angle_metrics, collision_free_metrics, regression_metrics, roc_auc
from depthnav.learn.targets import best_angle_index, collision_free_targets, regression_targets


def test_best_angle_is_the_middle_of_the_widest_tied_run():
    d = np.array([[1, 5, 5, 5, 1, 5, 5, 1, 1],       # run 1..3 -> 2
                  [5, 5, 1, 1, 1, 1, 1, 5, 5],       # equal runs: middle nearer the centre -> 7
                  [1, 1, 1, 1, 1, 1, 1, 1, 4.98],    # a unique maximum
                  [5, 5, 5, 5, 5, 5, 5, 5, 5],       # all tied -> centre
                  [4.99, 5, 1, 1, 1, 1, 1, 1, 1]],   # within tie_tolerance counts as tied
                 dtype=float)
    assert best_angle_index(d, 0.05).tolist() == [2, 7, 8, 4, 0]
    assert regression_targets(d, np.linspace(-0.4, 0.4, 9), 0.05)[3] == pytest.approx(0.0)


def test_collision_free_targets_use_the_threshold_inclusively():
    assert collision_free_targets(np.array([[3.99, 4.0, 4.5]]), 4.0).tolist() == [[0, 1, 1]]


def test_roc_auc_matches_pairwise_counting():
    rng = np.random.default_rng(0)
    s = rng.integers(0, 5, 300).astype(float)  # many ties
    y = rng.random(300) < 0.4
    pos, neg = s[y], s[~y]
    pairs = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    assert roc_auc(s, y) == pytest.approx(pairs / (len(pos) * len(neg)))
    assert np.isnan(roc_auc(s, np.zeros(300, bool)))


def test_collision_free_metrics_by_hand():
    p = np.array([[0.9, 0.8, 0.2], [0.6, 0.1, 0.7]])
    t = np.array([[1, 0, 0], [1, 1, 0]])
    m = collision_free_metrics(p, t)
    # predictions >= 0.5: [[1,1,0],[1,0,1]] -> tp 2, fp 2, fn 1, tn 1
    assert m["accuracy"] == pytest.approx(3 / 6)
    assert m["precision"] == pytest.approx(0.5) and m["recall"] == pytest.approx(2 / 3)
    # Most confident: row 0 angle 0 (free), row 1 angle 2 (blocked).
    assert m["top1_precision"] == pytest.approx(0.5) and m["top1_any_free"] == pytest.approx(0.5)
    assert m["top3_precision"] == pytest.approx(3 / 6) and m["top3_any_free"] == pytest.approx(1.0)
    assert m["per_angle"]["precision"] == pytest.approx([1.0, 0.0, 0.0])
    # Per-image accuracies 2/3 and 1/3: mean 0.5, sample sd sqrt(1/18), half-width 1.96 sd / sqrt(2).
    half = 1.96 * np.sqrt(1 / 18) / np.sqrt(2)
    assert m["accuracy_ci95"] == pytest.approx([0.5 - half, 0.5 + half])
    assert m["top1_precision_ci95"] == pytest.approx([0.5 - 1.96 * np.sqrt(0.5) / np.sqrt(2),
                                                      0.5 + 1.96 * np.sqrt(0.5) / np.sqrt(2)])


def test_the_interval_narrows_with_more_images_and_holds_the_mean():
    rng = np.random.default_rng(0)
    truth = rng.random((4000, 51)) < 0.6
    p = np.where(truth ^ (rng.random(truth.shape) < 0.1), 0.7, 0.3) + rng.uniform(-0.1, 0.1, truth.shape)  # 10% wrong
    few, many = collision_free_metrics(p[:100], truth[:100]), collision_free_metrics(p, truth)
    for m in (few, many):
        low, high = m["top5_precision_ci95"]
        assert low <= m["top5_precision"] <= high
    assert (many["accuracy_ci95"][1] - many["accuracy_ci95"][0]) < 0.25 * (few["accuracy_ci95"][1] - few["accuracy_ci95"][0])


def test_best_angle_and_regression_metrics():
    angles = np.linspace(-0.4, 0.4, 51)
    scores = np.zeros((2, 51))
    scores[0, 10] = 1.0
    scores[1, 30] = 1.0
    scores[1, 31] = 0.9
    m = best_angle_metrics(scores, np.array([10, 31]), angles)
    assert m["top1_accuracy"] == 0.5 and m["top5_accuracy"] == 1.0
    assert m["angle_mae"] == pytest.approx(0.016 / 2)
    r = regression_metrics(np.array([angles[5] + 0.001, 0.2]), np.array([5, 25]), angles)
    assert r["top1_accuracy"] == 0.5 and r["mae"] == pytest.approx((0.001 + 0.2) / 2)


def test_top_k_of_achievable_counts_what_a_perfect_ranking_could_get():
    """Image 0 has 2 free angles and the ranking finds 1 of them in its top 5 (top-5 precision
    1/5, of achievable 1/2); image 1 has none (left out); image 2 has 6 and the top 5 are all
    free (1). The mean over the two images with a free angle: 0.75."""
    truth = np.zeros((3, 8), int)
    truth[0, [0, 7]] = 1
    truth[2, :6] = 1
    p = np.tile(np.linspace(1.0, 0.2, 8), (3, 1))
    p[0, 0] = 0.0  # image 0: free angle 0 ranked last, free angle 7 first
    p[0, 7] = 0.99
    m = collision_free_metrics(p, truth)
    assert m["top5_precision"] == pytest.approx((1 / 5 + 0 + 5 / 5) / 3)
    assert m["top5_of_achievable"] == pytest.approx((1 / 2 + 1) / 2)
    assert m["images_with_free"] == pytest.approx(2 / 3)
    assert np.isnan(collision_free_metrics(p[1:2], truth[1:2])["top5_of_achievable"])
