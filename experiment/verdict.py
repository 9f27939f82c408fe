"""The answer an experiment gives, in sentences generated from its records: ``verdict.md``.

For an experiment with CADRL (``none``) and at least one other method, and evaluations during
training (``efficiency.json``): per other method, against CADRL, paired by seed,

1. the area under the greedy evaluation success curve (AUC): the mean paired difference, its
   sign-flip p-value, the smallest difference these seeds could detect (MDE) and the
   probability of improvement with its interval;
2. the RL episodes until evaluation success first reached 0.9 (censored at the budget) and the
   final greedy test success (its difference with the interval and the Holm-adjusted p-value
   of ``comparisons.json``);
3. what it means: faster or slower where a p-value is below 5 % after Holm's adjustment over
   the verdict's family (every other method's AUC and final test success against CADRL: two
   tests per method), else "not detected", with the effects the seeds could have detected.

No number is typed by hand: ``crowdnav-pz compare`` and ``merge`` write the file again from
``efficiency.json`` and ``comparisons.json`` (and the committed-results test checks it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from crowdnav_pz.experiment.comparisons import holm
from crowdnav_pz.experiment.plan import read_experiment
from crowdnav_pz.files.atomic import atomic_open
from crowdnav_pz.files.checked_json import read_json

VERDICT_FILE = "verdict.md"
"""The generated verdict of an experiment directory."""
BASE = "none"
"""The method every other is compared with (CADRL)."""
LEVEL = 0.05
"""Significance level of the verdict."""


def _pair(pairs: list[Mapping[str, Any]], a: str, b: str, metric: str) -> Mapping[str, Any]:
    for pair in pairs:
        if (pair["a"], pair["b"], pair["metric"]) == (a, b, metric):
            return pair
    raise ValueError(f"efficiency.json has no pair {a} vs {b} on {metric}")


def _test(comparisons: list[Mapping[str, Any]], method: str) -> Mapping[str, Any]:
    for entry in comparisons:
        if entry["metric"] != "success_rate":
            continue
        if (entry["first"], entry["second"]) in ((BASE, method), (method, BASE)):
            return entry
    raise ValueError(f"comparisons.json has no success_rate comparison of {method} and {BASE}")


def _p(value: float | None) -> str:
    if value is None:
        return "n/a"
    return f"{value:.2g}" if value >= 0.001 else f"{value:.1e}"


def _finite(value: float) -> float | None:
    return None if math.isnan(value) else value


def _n(value: float | None, form: str, sign: float = 1.0) -> str:
    """``value`` (times ``sign``) in ``form``, or ``n/a`` for a missing one (too few seeds)."""
    return "n/a" if value is None else format(sign * value, form)


def verdict_text(folder: Path) -> str | None:
    """The verdict of the experiment in ``folder`` as Markdown, or None when it has no CADRL,
    no other method or no ``efficiency.json``."""
    folder = Path(folder)
    experiment = read_experiment(folder)
    if experiment is None or BASE not in experiment.methods or len(experiment.methods) < 2:
        return None
    if not (folder / "efficiency.json").exists():
        return None
    efficiency = read_json(folder / "efficiency.json")
    comparisons = read_json(folder / "comparisons.json")["comparisons"]
    budget = experiment.episodes
    seeds = experiment.seeds
    world = f"{experiment.scenario} with {experiment.num_humans} human(s)"
    if experiment.store_timeouts:
        world += ", timeouts stored"
    lines = [
        "# Verdict",
        "",
        f"{world}, preset {experiment.preset}; seeds {seeds.start}-{seeds.stop - 1} "
        f"({len(seeds)} paired learnings per method), {budget} RL episodes each, evaluated "
        f"every {experiment.eval_every} on {experiment.eval_episodes} held-out scenarios; "
        f"every other method against CADRL, paired by seed (generated from efficiency.json "
        f"and comparisons.json).",
        "",
    ]
    methods = efficiency["methods"]
    others = [method for method in experiment.methods if method != BASE]
    family = []  # the verdict's tests: each method's AUC and final test success against CADRL
    for method in others:
        family += [
            _pair(efficiency["pairs"], method, BASE, "auc")["p_value"],
            _test(comparisons, method)["p_value"],
        ]
    adjusted = holm([float("nan") if p is None else p for p in family])
    lines[-2] += (
        f" p (Holm): adjusted over the verdict's {len(family)} tests (AUC and final test "
        "success of each method against CADRL)."
    )
    for position, method in enumerate(others):
        label = experiment.method_label(method)
        auc_holm, test_holm = adjusted[2 * position], adjusted[2 * position + 1]
        auc = _pair(efficiency["pairs"], method, BASE, "auc")
        reach = _pair(efficiency["pairs"], method, BASE, "reach_0.9")
        improvement = auc["probability_of_improvement"]
        test = _test(comparisons, method)
        sign = 1.0 if test["first"] == method else -1.0
        low, high = (test["low"], test["high"]) if sign > 0 else (test["high"], test["low"])
        never = (methods[method]["reach_0.9"]["censored"], methods[BASE]["reach_0.9"]["censored"])
        auc_found = auc_holm < LEVEL  # NaN (too few seeds) compares false
        test_found = test_holm < LEVEL
        if auc_found or test_found:
            faster = auc["mean_difference"] > 0 if auc_found else sign * test["difference"] > 0
            answer = "learns faster than CADRL" if faster else "learns slower than CADRL"
            answer += " (detected at 5 %)"
        else:
            answer = "differs from CADRL by nothing these seeds detect"
        lines += [
            f"- **{label}** {answer}. AUC {_n(auc['mean_difference'], '+.3f')} "
            f"(p {_p(auc['p_value'])}, p (Holm) {_p(_finite(auc_holm))}, MDE "
            f"{_n(auc['minimal_detectable_effect'], '.3f')}), "
            f"P({label} > CADRL) {_n(improvement['value'], '.2f')} "
            f"[{_n(improvement['low'], '.2f')}, {_n(improvement['high'], '.2f')}]; episodes to "
            f"success 0.9 {_n(reach['mean_difference'], '+.1f')} (p {_p(reach['p_value'])}, "
            f"MDE {_n(reach['minimal_detectable_effect'], '.0f')}; never reached: {never[0]} "
            f"vs {never[1]} of {len(seeds)}); final test success "
            f"{_n(test['difference'], '+.3f', sign)} [{_n(low, '+.3f', sign)}, "
            f"{_n(high, '+.3f', sign)}] (p {_p(test['p_value'])}, p (Holm) "
            f"{_p(_finite(test_holm))}, MDE {_n(test['mde'], '.3f')}).",
        ]
    return "\n".join(lines) + "\n"


def write_verdict(folder: Path) -> Path | None:
    """Write :func:`verdict_text` to ``folder/verdict.md`` atomically (nothing when there is
    no verdict to give); return its path."""
    text = verdict_text(folder)
    if text is None:
        return None
    path = Path(folder) / VERDICT_FILE
    with atomic_open(path) as handle:
        handle.write(text)
    return path
