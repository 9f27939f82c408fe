"""Paired comparisons of an experiment's methods: the sign-flip test, bootstrap intervals, the
paper's ordering."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from crowdnav_pz.experiment.comparisons import (
    BOOTSTRAP_SAMPLES,
    bootstrap_interval,
    compare_methods,
    comparisons_markdown,
    equivalence_p_value,
    holm,
    paper_ordering,
    sign_flip_p_value,
    values_from_results,
)
from crowdnav_pz.experiment.reports import comparisons_record, results_record
from crowdnav_pz.experiment.statistics import RunData, aggregate_runs
from crowdnav_pz.experiment.survival import log_rank_p_value


def _values(success, reward, reach):
    return {"success_rate": success, "total_reward": reward, "first_reach": reach}


def test_bootstrap_interval_of_constant_and_of_spread_differences():
    assert bootstrap_interval(np.full(7, 0.25)) == (0.25, 0.25, 0.25)
    mean, low, high = bootstrap_interval(np.array([-1.0, 1.0, -1.0, 1.0, 0.0, 0.0]))
    assert mean == 0.0 and low < 0.0 < high
    # the percentile interval of the mean lies within the differences' range, and is seeded
    again = bootstrap_interval(np.array([-1.0, 1.0, -1.0, 1.0, 0.0, 0.0]))
    assert again == (mean, low, high) and low >= -1.0 and high <= 1.0
    assert all(math.isnan(x) for x in bootstrap_interval(np.zeros(0)))
    mean, low, high = bootstrap_interval(np.array([0.3]))  # one seed: no interval
    assert mean == 0.3 and math.isnan(low) and math.isnan(high)


def test_bootstrap_interval_matches_a_direct_resampling():
    differences = np.array([0.3, -0.1, 0.2, 0.5, 0.0])
    rng = np.random.default_rng(0)
    picks = rng.integers(0, 5, size=(BOOTSTRAP_SAMPLES, 5))
    expected = np.quantile(differences[picks].mean(axis=1), [0.025, 0.975])
    _, low, high = bootstrap_interval(differences)
    assert (low, high) == pytest.approx(tuple(expected))


def _brute_force_p_value(differences: list[float]) -> float:
    observed = abs(sum(differences)) / len(differences)
    flips = list(itertools.product((1.0, -1.0), repeat=len(differences)))
    reach = [abs(sum(s * d for s, d in zip(signs, differences, strict=True))) / len(differences)
             >= observed - 1e-12 for signs in flips]  # fmt: skip
    return sum(reach) / len(flips)


def test_sign_flip_p_value_is_the_exact_randomisation_test():
    assert sign_flip_p_value(np.ones(10)) == 2 / 1024  # all 10 seeds one way
    assert sign_flip_p_value(np.ones(5)) == 2 / 32  # 5 seeds can never reach 5 %
    assert sign_flip_p_value(np.array([1.0] * 4 + [0.0] * 6)) == 2 / 16  # 4 of 10 seeds differ
    assert sign_flip_p_value(np.zeros(6)) == 1.0 and sign_flip_p_value(np.array([0.3])) == 1.0
    assert math.isnan(sign_flip_p_value(np.zeros(0)))
    differences = [0.3, -0.1, 0.2, 0.5, 0.0, 0.25, -0.05, 0.4]
    assert sign_flip_p_value(np.array(differences)) == _brute_force_p_value(differences)
    # beyond 16 seeds: random sign assignments, seeded, close to the exact share
    many = np.linspace(-0.5, 1.0, 18)
    sampled = sign_flip_p_value(many)
    assert sampled == sign_flip_p_value(many)
    assert sampled == pytest.approx(_brute_force_p_value(list(many)), abs=0.005)


def test_equal_methods_are_detected_different_at_most_5_percent_of_the_time():
    rng = np.random.default_rng(7)
    detected = 0
    trials = 200
    for _ in range(trials):
        draws = {m: _values(*(list(rng.normal(size=6)) for _ in range(3))) for m in ("a", "b")}
        detected += sum(c.better != "-" for c in compare_methods(draws, samples=100))
    assert detected / (3 * trials) <= 0.05


def test_compare_methods_names_the_favoured_method_per_metric_direction():
    values = {
        "dta": _values([1.0] * 8, [0.4] * 8, [20.0, 30.0, 25.0, 19.0, 19.0, 40.0, 22.0, 18.0]),
        "none": _values(
            [0.0] * 8,
            [0.4, 0.3, 0.5, 0.4, 0.4, 0.4, 0.4, 0.4],
            [120.0, 130.0, 90.0, 99.0, 1001.0, 41.0, 300.0, 77.0],
        ),
    }
    found = {c.metric: c for c in compare_methods(values)}
    assert set(found) == {"success_rate", "total_reward", "first_reach"}
    assert found["success_rate"].better == "dta" and found["success_rate"].difference == 1.0
    assert found["success_rate"].p_value == 2 / 256
    # Holm over the pair's three metrics: the two smallest p (2/256 each) times 3, then 2
    # (kept monotone), the largest (total reward) times 1
    assert found["success_rate"].p_holm == found["first_reach"].p_holm == 3 * 2 / 256
    assert found["total_reward"].p_holm == found["total_reward"].p_value
    assert found["total_reward"].better == "-"  # differences 0, 0.1, -0.1, 0, 0, 0, 0, 0
    # ... and not detected is not equal: within +/- 0.05 by TOST it is
    assert found["total_reward"].verdict == "equivalent"
    # the effect these 8 seeds could detect: (t(0.975, 7) + t(0.8, 7)) sd / sqrt(8)
    d = np.array([0.0, 0.1, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    expected = (2.364624251592785 + 0.8960296443137515) * d.std(ddof=1) / math.sqrt(8)
    assert found["total_reward"].mde == pytest.approx(expected, rel=1e-9)
    assert found["success_rate"].mde == 0.0  # every seed the same difference
    assert found["success_rate"].verdict == "dta better"
    # first reach: lower is better, so a negative difference favours the first method
    assert found["first_reach"].difference == pytest.approx((193.0 - 1858.0) / 8)
    assert found["first_reach"].p_value == 2 / 256 and found["first_reach"].better == "dta"
    assert all(c.pairs == 8 and (c.first, c.second) == ("dta", "none") for c in found.values())
    # a method with fewer learnings is paired over the seeds both have
    fewer = {"dta": values["dta"], "none": _values([0.0] * 5, [0.4] * 5, [1.0] * 5)}
    assert {c.pairs for c in compare_methods(fewer)} == {5}


def test_six_seeds_detect_nothing_after_holm():
    """With 6 seeds the sign-flip test's smallest p is 2/64: below 5 % alone, not after
    Holm's factor 3 for the pair's three metrics."""
    values = {"a": _values([1.0] * 6, [0.4] * 6, [1.0] * 6),
              "b": _values([0.0] * 6, [0.0] * 6, [101.0] * 6)}  # fmt: skip
    for c in compare_methods(values):
        assert c.p_value == 2 / 64 and c.p_holm == pytest.approx(3 * 2 / 64)
        assert c.better == "-" and c.verdict == "not detected"


def test_holm_adjustment_by_hand():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.01]) == pytest.approx([0.5, 0.02])
    adjusted = holm([float("nan"), 0.02, 0.2])
    assert math.isnan(adjusted[0]) and adjusted[1:] == pytest.approx([0.04, 0.2])
    assert holm([0.9, 0.8]) == pytest.approx([1.0, 1.0])  # 0.8 x 2 capped at 1, then monotone
    assert holm([]) == []
    multipletests = pytest.importorskip("statsmodels.stats.multitest").multipletests
    rng = np.random.default_rng(4)
    for _ in range(20):
        p = rng.uniform(0, 0.2, size=int(rng.integers(1, 6)))
        assert holm(p.tolist()) == pytest.approx(multipletests(p, method="holm")[1].tolist())


def test_equivalence_is_two_one_sided_sign_flip_tests():
    d = np.array([0.01, -0.02, 0.0, 0.015, -0.01, 0.005, 0.0, -0.005])
    # by hand: both shifted samples are of one sign, so each one-sided p is 1 / 2^8
    assert equivalence_p_value(d, 0.05) == pytest.approx(1 / 256)
    brute = []
    for shifted, upper in ((d + 0.012, True), (d - 0.012, False)):
        observed = shifted.mean()
        means = [np.dot(signs, shifted) / 8 for signs in itertools.product((1, -1), repeat=8)]
        hits = [m >= observed - 1e-12 if upper else m <= observed + 1e-12 for m in means]
        brute.append(np.mean(hits))
    assert equivalence_p_value(d, 0.012) == pytest.approx(max(brute))
    assert equivalence_p_value(d + 1.0, 0.05) == 1.0  # far outside the margin
    assert equivalence_p_value(d, 0.0) == 1.0 and math.isnan(equivalence_p_value([], 0.1))
    # identical methods on 3 seeds: p = 1/8 at best, never equivalent at 5 %
    assert equivalence_p_value(np.zeros(3), 0.1) == pytest.approx(1 / 8)


def test_log_rank_marks_censored_learnings_and_favours_the_faster_method():
    early = _values([1.0] * 8, [0.1] * 8, [20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0])
    late = _values([1.0] * 8, [0.1] * 8, [500.0, 1001.0, 1001.0, 700.0, 1001.0, 1001.0, 800.0,
                                           1001.0])  # fmt: skip
    early["first_reach_observed"] = [True] * 8
    late["first_reach_observed"] = [r < 1001 for r in late["first_reach"]]
    found = {c.metric: c for c in compare_methods({"a": early, "b": late})}
    expected = log_rank_p_value(early["first_reach"], early["first_reach_observed"],
                                late["first_reach"], late["first_reach_observed"])  # fmt: skip
    assert found["first_reach"].p_log_rank == expected < 0.001
    assert math.isnan(found["success_rate"].p_log_rank)
    # without the flags, no log-rank test
    del early["first_reach_observed"]
    assert math.isnan({c.metric: c for c in compare_methods({"a": early, "b": late})}[
        "first_reach"].p_log_rank)  # fmt: skip


def test_compare_methods_leaves_out_seeds_a_method_lacks():
    values = {
        "a": _values([1.0, None, 0.0], [0.1, 0.2, 0.3], [1.0, 2.0, 3.0]),
        "b": _values([0.0, 1.0, 0.0], [0.1, 0.2, 0.3], [1.0, 2.0, 3.0]),
    }
    found = {c.metric: c for c in compare_methods(values)}
    assert found["success_rate"].pairs == 2 and found["success_rate"].difference == 0.5
    assert found["total_reward"].difference == 0.0 and found["total_reward"].better == "-"
    record = found["success_rate"].to_dict()
    assert record["first"] == "a" and record["pairs"] == 2


def test_paper_ordering_holds_contradicted_or_undetermined():
    same = [0.5] * 8
    values = {
        "none": _values([1.0] * 8, same, same),
        "dta": _values([1.0] * 8, same, same),
        "nrs": _values([0.0] * 8, same, same),
    }
    verdict = paper_ordering(compare_methods(values))
    # equal successes: DTA equivalent to CADRL; CADRL detected better than NRS
    assert verdict["success_rate"] == {
        "dta vs none": "equivalent", "none vs nrs": "none better", "ordering": "holds"
    }  # fmt: skip
    # equal total rewards everywhere: CADRL > NRS is contradicted by their equivalence
    assert verdict["total_reward"] == {
        "dta vs none": "equivalent", "none vs nrs": "equivalent", "ordering": "contradicted"
    }  # fmt: skip
    values["none"]["success_rate"] = [1.0] * 8
    values["dta"]["success_rate"] = [0.0] * 8
    ordering = paper_ordering(compare_methods(values))["success_rate"]
    assert ordering["dta vs none"] == "none better" and ordering["ordering"] == "contradicted"
    values["dta"]["total_reward"] = [0.9] * 8
    assert paper_ordering(compare_methods(values))["total_reward"]["dta vs none"] == "dta better"
    # noisy and few: nothing detected, nothing equivalent -> undetermined, never "holds"
    noisy = {
        "none": _values([0.0, 1.0, 0.0], [0.1, 0.9, 0.4], [10.0, 900.0, 400.0]),
        "dta": _values([1.0, 0.0, 1.0], [0.8, 0.2, 0.5], [800.0, 20.0, 500.0]),
        "nrs": _values([0.0, 0.0, 1.0], [0.3, 0.1, 0.6], [300.0, 100.0, 200.0]),
    }
    for metric, entry in paper_ordering(compare_methods(noisy)).items():
        assert entry["ordering"] == "undetermined", metric
        assert entry["dta vs none"] == "not detected"
    assert paper_ordering(compare_methods({"none": values["none"], "a": values["dta"]})) == {}
    text = comparisons_markdown(compare_methods(values), {"none": "CADRL", "dta": "CADRL+DTA"})
    assert (
        "| CADRL | CADRL+DTA | success_rate | 8 | 1 | [1, 1] | 0.00781 | 0.0234 | ±0.1 | 1 "
        "|  | CADRL better | 0 |" in text
    )
    assert "success_rate: the paper's ordering DTA >= CADRL > NRS is contradicted" in text


def _run(name: str, returns: list[float], success: float, reward: float) -> RunData:
    evaluation = {"success_rate": success, "total_reward": reward, "navigation_time": 10.0,
                  "collision_rate": 0.0}  # fmt: skip
    returns_array = np.array(returns, dtype=float)
    return RunData(name, returns_array, np.full(len(returns), 10.0), evaluation)


def test_aggregate_pairs_by_seed_and_censors_first_reach_at_the_budget():
    runs = {
        "dta": [_run("d0", [0.1, 0.1, 0.1], 1.0, 0.4), _run("d1", [0.1, 0.1, 0.1], 1.0, 0.3)],
        "none": [_run("n0", [0.0, 0.0, 0.0], 0.0, 0.0), _run("n1", [0.0, 0.1, 0.1], 1.0, 0.2)],
    }
    result = aggregate_runs(runs, window=2, threshold=0.08)
    found = {c.metric: c for c in result.comparisons}
    # first reach: dta 1, 1; none never (counts as its 3 RL episodes), 2 -> differences -2, -1
    assert found["first_reach"].difference == pytest.approx(-1.5)
    # two seeds cannot detect anything: 2 of the 4 sign assignments are as far from 0
    assert found["first_reach"].p_value == 0.5 and found["first_reach"].better == "-"
    assert found["success_rate"].difference == 0.5 and found["success_rate"].better == "-"
    record = comparisons_record(result)
    assert record["comparisons"][0]["first"] == "dta" and record["paper_ordering"] == {}
    assert record["bootstrap"]["samples"] == BOOTSTRAP_SAMPLES


def test_comparisons_from_results_json_equal_the_aggregates():
    runs = {
        "none": [_run("n0", [0.0, 0.0, 0.0], 0.0, 0.0), _run("n1", [0.0, 0.1, 0.1], 1.0, 0.2),
                 _run("n2", [0.1, 0.1, 0.0], 1.0, 0.3)],
        "dta": [_run("d0", [0.1, 0.1, 0.1], 1.0, 0.4), _run("d1", [0.0, 0.0, 0.2], 0.0, 0.1),
                _run("d2", [0.0, 0.0, 0.0], 0.0, 0.0)],
    }  # fmt: skip
    result = aggregate_runs(runs, window=2, threshold=0.08)
    again = compare_methods(values_from_results(results_record(result), rl_episodes=3))
    assert [c.to_dict() for c in again] == [c.to_dict() for c in result.comparisons]
    record = results_record(result)
    record["methods"]["dta"]["metrics"]["success_rate"]["values"].pop()  # a missing value
    with pytest.raises(ValueError, match="dta: 2 success_rate values for 3 learnings"):
        values_from_results(record, rl_episodes=3)
