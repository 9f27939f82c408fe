"""Sample-efficiency scores and aggregates: hand-computed cases, and rliable and scipy /
statsmodels as oracles (test dependencies, never imported by the package)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics
from scipy import stats
from statsmodels.stats.power import TTestPower

from crowdnav_pz.experiment.efficiency import (
    EvalCurve,
    check_curve,
    efficiency_report,
    improvement_estimate,
    interval_estimates,
    iqm,
    learning_scores,
    mean,
    median,
    minimal_detectable_effect,
    optimality_gap,
    performance_profile,
    performance_profile_band,
    probability_of_improvement,
    student_t_cdf,
    student_t_quantile,
)


def test_learning_scores_by_hand() -> None:
    curve = check_curve(np.array([0, 25, 50, 75, 100]), np.array([0.0, 0.2, 0.6, 0.9, 1.0]))
    scores = learning_scores(curve)
    # trapezoids: 25 (0 + .2) / 2 + 25 (.2 + .6) / 2 + 25 (.6 + .9) / 2 + 25 (.9 + 1) / 2 = 55
    assert scores.auc == pytest.approx(0.55, abs=1e-15)
    assert scores.reach == {0.5: 50, 0.9: 75} and scores.censored == {0.5: False, 0.9: False}
    assert scores.final == 1.0 and scores.budget == 100


def test_an_uneven_last_interval_and_censoring() -> None:
    curve = check_curve(np.array([0, 25, 50, 60]), np.array([0.1, 0.3, 0.5, 0.4]))
    scores = learning_scores(curve)
    expected = (25 * 0.4 / 2 + 25 * 0.8 / 2 + 10 * 0.9 / 2) / 60
    assert scores.auc == pytest.approx(expected, abs=1e-15)
    assert scores.reach == {0.5: 50, 0.9: 60} and scores.censored == {0.5: False, 0.9: True}
    assert scores.final == 0.4
    flat = learning_scores(check_curve(np.array([0, 10]), np.array([1.0, 1.0])))
    assert flat.auc == 1.0 and flat.reach == {0.5: 0, 0.9: 0}


@pytest.mark.parametrize(
    ("episodes", "success", "message"),
    [
        ([0], [0.5], ">= 2 points"),
        ([0, 10], [0.5], ">= 2 points"),
        ([5, 10], [0.5, 0.6], "start at 0"),
        ([0, 10, 10], [0.5, 0.6, 0.7], "increase"),
        ([0, 10], [0.5, 1.5], r"\[0, 1\]"),
        ([0, 10], [0.5, float("nan")], r"\[0, 1\]"),
    ],
)
def test_bad_curves_are_refused(episodes: list, success: list, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        check_curve(np.array(episodes), np.array(success))


@pytest.fixture
def scores() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    dta = np.clip(rng.normal(0.6, 0.2, size=(12, 3)), 0, 1)
    cadrl = np.clip(rng.normal(0.5, 0.25, size=(12, 3)), 0, 1)
    cadrl[0, 0] = dta[0, 0]  # a tie across methods
    return {"dta": dta, "cadrl": cadrl}


def test_point_estimates_equal_rliables(scores: dict[str, np.ndarray]) -> None:
    for x in scores.values():
        assert mean(x) == pytest.approx(metrics.aggregate_mean(x), abs=1e-12)
        assert median(x) == pytest.approx(metrics.aggregate_median(x), abs=1e-12)
        assert iqm(x) == pytest.approx(metrics.aggregate_iqm(x), abs=1e-12)
        assert optimality_gap(x) == pytest.approx(metrics.aggregate_optimality_gap(x), abs=1e-12)
        taus = np.linspace(0, 1, 21)
        expected = rly.create_performance_profile({"x": x}, taus, reps=50)[0]["x"]
        np.testing.assert_allclose(performance_profile(x, taus), expected, atol=1e-12)
    ours = probability_of_improvement(scores["dta"], scores["cadrl"])
    theirs = metrics.probability_of_improvement(scores["dta"], scores["cadrl"])
    assert ours == pytest.approx(theirs, abs=1e-12)
    assert probability_of_improvement(scores["dta"], scores["dta"]) == 0.5


def test_iqm_of_a_small_case_by_hand() -> None:
    # 8 scores: drop the 2 lowest and 2 highest, mean of 3, 4, 5, 6
    assert iqm(np.array([[1, 2, 3, 4], [5, 6, 7, 8]]).T.reshape(4, 2)) == 4.5
    assert optimality_gap(np.array([[0.5], [1.5]])) == 0.25  # 1 - mean(0.5, 1)


def test_intervals_agree_with_rliables_stratified_bootstrap(scores: dict) -> None:
    x = scores["dta"]
    ours = interval_estimates(x, np.random.default_rng(0), reps=5000)
    functions = {
        "mean": metrics.aggregate_mean,
        "median": metrics.aggregate_median,
        "iqm": metrics.aggregate_iqm,
        "optimality_gap": metrics.aggregate_optimality_gap,
    }
    for name, function in functions.items():
        point, interval = rly.get_interval_estimates(
            {"x": x},
            lambda s, f=function: np.array([f(s)]),
            reps=5000,
            random_state=np.random.RandomState(1),
        )
        assert ours[name].value == pytest.approx(point["x"][0], abs=1e-12)
        # two bootstraps of 5000 resamples: their percentiles agree to Monte-Carlo noise (~0.001)
        assert ours[name].low == pytest.approx(interval["x"][0][0], abs=0.01), name
        assert ours[name].high == pytest.approx(interval["x"][1][0], abs=0.01), name
        assert ours[name].low <= ours[name].value <= ours[name].high


def test_improvement_interval_agrees_with_rliable(scores: dict) -> None:
    x, y = scores["dta"][:, :1], scores["cadrl"][:, :1]  # one task: rliable's is slow
    ours = improvement_estimate(x, y, np.random.default_rng(0), reps=2000)
    point, interval = rly.get_interval_estimates(
        {"p": [x, y]},
        lambda a, b: np.array([metrics.probability_of_improvement(a, b)]),
        reps=2000,
        random_state=np.random.RandomState(1),
    )
    assert ours.value == pytest.approx(point["p"][0], abs=1e-12)
    assert ours.low == pytest.approx(interval["p"][0][0], abs=0.03)  # noise ~0.009
    assert ours.high == pytest.approx(interval["p"][1][0], abs=0.03)


def test_profile_band_contains_the_profile_and_is_seeded(scores: dict) -> None:
    taus = np.linspace(0, 1, 11)
    profile, low, high = performance_profile_band(scores["dta"], taus, np.random.default_rng(3))
    assert np.all(low <= profile + 1e-12) and np.all(profile <= high + 1e-12)
    again = performance_profile_band(scores["dta"], taus, np.random.default_rng(3))
    np.testing.assert_array_equal(again[1], low)
    assert profile[0] == np.mean(scores["dta"] > 0) and profile[-1] == 0.0


@pytest.mark.parametrize("df", [1, 2, 3, 4, 5, 9, 10, 49, 200])
def test_student_t_equals_scipy(df: int) -> None:
    for p in (0.001, 0.2, 0.5, 0.8, 0.975, 0.999):
        assert student_t_quantile(p, df) == pytest.approx(stats.t.ppf(p, df), abs=1e-9)
    for t in (-4.0, -1.0, 0.0, 0.3, 2.0, 10.0):
        assert student_t_cdf(t, df) == pytest.approx(stats.t.cdf(t, df), abs=1e-12)


@pytest.mark.parametrize("n", [10, 20, 50, 100])
def test_minimal_detectable_effect_is_near_the_exact_power_solution(n: int) -> None:
    differences = np.random.default_rng(n).normal(0.1, 0.3, size=n)
    sd = np.std(differences, ddof=1)
    ours = minimal_detectable_effect(differences)
    expected = (stats.t.ppf(0.975, n - 1) + stats.t.ppf(0.8, n - 1)) * sd / math.sqrt(n)
    assert ours == pytest.approx(expected, rel=1e-9)
    exact = TTestPower().solve_power(nobs=n, alpha=0.05, power=0.8, alternative="two-sided") * sd
    assert ours == pytest.approx(exact, rel=0.03)  # the approximation, against noncentral t
    assert math.isnan(minimal_detectable_effect([0.2]))


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(ValueError, match="finite"):
        mean(np.array([[np.nan]]))
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(np.zeros((3, 2)), np.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"p=1.0 must lie in \(0, 1\)"):
        student_t_quantile(1.0, 3)
    with pytest.raises(ValueError, match="df=0"):
        student_t_quantile(0.5, 0)


def _curve(success: list[float], every: int = 25) -> EvalCurve:
    return check_curve(np.arange(len(success)) * every, np.array(success))


def test_the_report_compares_methods_paired_by_seed() -> None:
    rng = np.random.default_rng(2)
    fast, slow = [], []
    for _ in range(12):
        ramp = np.clip(np.linspace(0, 1.2, 9) + rng.normal(0, 0.05, 9), 0, 1)
        fast.append(_curve(list(ramp)))
        slow.append(_curve([0.0, *ramp[:-2], 0.4]))  # one point later; never 0.9 at the end
    slow[0] = _curve([0.0] * 9)  # never reaches 0.5: censored
    report = efficiency_report({"dta": fast, "none": slow}, reps=500)
    methods = report["methods"]
    assert methods["none"]["reach_0.5"]["censored"] == 1
    assert methods["none"]["reach_0.5"]["values"][0] == 200.0  # the budget
    assert methods["dta"]["auc"]["values"] == [learning_scores(c).auc for c in fast]
    auc = methods["dta"]["auc"]
    assert auc["mean"]["low"] <= auc["mean"]["value"] <= auc["mean"]["high"]
    pair = next(
        p for p in report["pairs"] if (p["a"], p["b"], p["metric"]) == ("dta", "none", "auc")
    )
    assert pair["seeds"] == 12 and pair["mean_difference"] > 0
    assert pair["p_value"] < 0.01 and pair["probability_of_improvement"]["value"] > 0.7
    reach = next(
        p for p in report["pairs"] if (p["a"], p["b"], p["metric"]) == ("dta", "none", "reach_0.5")
    )
    assert reach["mean_difference"] < 0 and reach["probability_of_improvement"]["value"] > 0.5
    assert report == efficiency_report({"dta": fast, "none": slow}, reps=500)  # seeded


def test_an_interval_band_is_drawn_between_its_edges(tmp_path) -> None:
    from PIL import Image

    from crowdnav_pz.viz.plots import CurveBand, plot_curves

    x = np.linspace(0, 1, 11)
    band = CurveBand.interval("m", x, np.full(11, 0.5), np.full(11, 0.2), np.full(11, 0.8))
    narrow = CurveBand.interval("m", x, np.full(11, 0.5), np.full(11, 0.5), np.full(11, 0.5))
    wide_png, narrow_png = tmp_path / "wide.png", tmp_path / "narrow.png"
    plot_curves(wide_png, [band], ylabel="y")
    plot_curves(narrow_png, [narrow], ylabel="y")

    def blue(path) -> int:  # pixels of the first colour (C0, blue), the band's at alpha 0.25
        image = np.asarray(Image.open(path).convert("RGB")).astype(int)
        return int((image[..., 2] - image[..., 0] > 25).sum())

    shaded = [blue(wide_png), blue(narrow_png)]
    assert shaded[0] > 2 * shaded[1]  # the band's colour fills the interval
    with pytest.raises(ValueError, match="low and high go together"):
        CurveBand("m", x, x, x, low=x)
