"""Building a shaper by method name, and the table of every method's options and defaults.

The defaults are the paper's choices (the points the paper leaves open are options, off by
default); a CLI exposes :data:`SHAPING_OPTIONS` and a run's config records
:func:`resolve_options`' result.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from crowdnav_pz.numbers import bounded_int
from crowdnav_pz.shaping.base import NoShaper, SeriesShaper
from crowdnav_pz.shaping.distance import GoalDistanceShaper
from crowdnav_pz.shaping.dta import DTAShaper
from crowdnav_pz.shaping.nrs import NRSShaper
from crowdnav_pz.shaping.potential import check_finite, check_flag, check_unit_interval
from crowdnav_pz.shaping.series import SubgoalSeries, default_series

SHAPING_METHODS: tuple[str, ...] = ("none", "dta", "nrs", "distance")
"""The shaping methods: plain CADRL, SARSA-RS with DTA, naive reward shaping, and a goal-distance
potential that needs no subgoals (not the paper's: the sanity reference of the evidence)."""

SHAPING_OPTIONS: Mapping[str, Mapping[str, object]] = MappingProxyType(
    {
        "none": MappingProxyType({}),
        "dta": MappingProxyType(
            {
                "alpha_v": 0.001,
                "gamma_v": 0.9,
                "update_on_failure": False,
                "zero_terminal_potential": False,
                "shape_lookahead": False,
                "learn_from_demonstrations": False,
                "chain_subgoals": False,
            }
        ),
        "nrs": MappingProxyType(
            {
                "eta": 1.0,
                "zero_terminal_potential": False,
                "shape_lookahead": False,
                "chain_subgoals": False,
            }
        ),
        "distance": MappingProxyType({"scale": 0.1, "shape_lookahead": False}),
    }
)
"""Each method's options and their defaults (read-only)."""

RECORDED_WHEN_SET: frozenset[str] = frozenset({"learn_from_demonstrations", "chain_subgoals"})
"""Options that :func:`resolve_options` leaves out of its result at their default, so that the
records (a run's ``config.json``, a shaper's state) of runs that do not use them hold exactly the
paper's options."""
RECORDED_WHEN_SET_BY_METHOD: Mapping[str, frozenset[str]] = MappingProxyType(
    {"distance": frozenset({"shape_lookahead"})}
)
"""Further options left out at their default for one method (added after runs of it were
recorded: their records stay valid)."""

SHAPING_OPTION_HELP: Mapping[str, str] = MappingProxyType(
    {
        "alpha_v": "learning rate of DTA's abstract value table V(z), in (0, 1]",
        "gamma_v": "per-step discount of DTA's abstract SMDP, in (0, 1]",
        "update_on_failure": "DTA: update V(z) towards r_h (terminal value 0) on collision/timeout",
        "zero_terminal_potential": "the potential of a terminal state is 0 (so F = -Phi(s))",
        "shape_lookahead": "the learner adds F to its action lookahead (via potential_batch)",
        "eta": "NRS: the potential of a subgoal state, a finite number",
        "learn_from_demonstrations": "DTA: learn V(z) from the imitation demonstrations too, "
        "before RL starts (else V is 0 until the learner first succeeds)",
        "scale": "distance: the goal-distance potential's slope -Phi/d (1/m), in (0, 100]",
        "chain_subgoals": "several humans: pass behind human_0, then human_1, ... in turn (a "
        "chain of subgoals) instead of behind each in any order (a partial order without edges)",
    }
)
"""One line of help per option name, for a CLI."""

_CHECKS = MappingProxyType(
    {
        "alpha_v": check_unit_interval,
        "gamma_v": check_unit_interval,
        "eta": check_finite,
        "update_on_failure": check_flag,
        "zero_terminal_potential": check_flag,
        "shape_lookahead": check_flag,
        "learn_from_demonstrations": check_flag,
        "chain_subgoals": check_flag,
        "scale": check_finite,  # its range: GoalDistanceShaper's own check
    }
)

SERIES_OPTIONS: frozenset[str] = frozenset({"chain_subgoals"})
"""Options that choose the default subgoal series (:func:`make_shaper` builds it) rather than
configure the shaper; a shaper's own ``options`` leave them out."""

_CLASSES: Mapping[str, type[SeriesShaper]] = MappingProxyType(
    {"none": NoShaper, "dta": DTAShaper, "nrs": NRSShaper, "distance": GoalDistanceShaper}
)


def _check_method(method: object) -> str:
    if not isinstance(method, str) or method not in SHAPING_METHODS:
        raise ValueError(
            f"shaping method {method!r} is unknown; accepted: {', '.join(SHAPING_METHODS)}"
        )
    return method


def resolve_options(method: str, options: Mapping[str, object] | None = None) -> dict[str, object]:
    """The full option set of ``method``: the defaults overridden by ``options``, checked.

    Returns:
        a new dict of plain Python values (floats and bools), in :data:`SHAPING_OPTIONS`'
        order, fit for a run's config record; options of :data:`RECORDED_WHEN_SET` are left
        out at their default.

    Raises:
        ValueError: on an unknown method, an option the method does not take (naming it and
            listing the accepted ones), or a value out of its range.
    """
    method = _check_method(method)
    accepted = SHAPING_OPTIONS[method]
    options = dict(options or {})
    for name in options:
        if name not in accepted:
            listing = ", ".join(accepted) if accepted else "none"
            raise ValueError(
                f"shaping option {name!r} is unknown for method {method!r}; accepted: {listing}"
            )
    merged = {**accepted, **options}
    resolved = {name: _CHECKS[name](name, merged[name]) for name in accepted}
    when_set = RECORDED_WHEN_SET | RECORDED_WHEN_SET_BY_METHOD.get(method, frozenset())
    return {
        name: value
        for name, value in resolved.items()
        if name not in when_set or value != accepted[name]
    }


def make_shaper(
    method: str,
    *,
    gamma: float,
    num_humans: int,
    series: SubgoalSeries | None = None,
    **options: object,
) -> SeriesShaper:
    """A shaper for ``method`` (``none``, ``dta``, ``nrs`` or ``distance``).

    Args:
        method: one of :data:`SHAPING_METHODS`.
        gamma: the learner's per-step discount, ``0.9 ** (dt v_pref)``, in ``(0, 1]``.
        num_humans: number of humans in the robot's observation, >= 1; fixes the default
            series (:func:`crowdnav_pz.shaping.series.default_series`; with the option
            ``chain_subgoals``, the humans in index order).
        series: a custom subgoal series instead of the default one (it fixes its own order:
            ``chain_subgoals`` is then refused).
        **options: the method's options (:data:`SHAPING_OPTIONS`); missing ones take the
            defaults.

    Returns:
        a :class:`NoShaper`, :class:`DTAShaper`, :class:`NRSShaper` or
        :class:`~crowdnav_pz.shaping.distance.GoalDistanceShaper` (which tracks the series only
        to count the subgoals achieved, as ``none`` does); its ``options`` give the resolved
        values.

    Raises:
        ValueError: on an unknown method or option, or a bad value (naming it and the range).
    """
    resolved = resolve_options(method, options)
    chain = bool(resolved.pop("chain_subgoals", False))
    gamma = check_unit_interval("gamma", gamma)
    if series is None:
        series = default_series(num_humans, chain=chain)
    elif chain:
        raise ValueError(
            "chain_subgoals=True orders the default series; a custom series fixes its own order "
            "(pass SubgoalSeries.chain(...) instead)"
        )
    elif not isinstance(series, SubgoalSeries):
        raise ValueError(f"series={series!r} must be a SubgoalSeries or None")
    elif bounded_int(num_humans, 1) is None:
        raise ValueError(f"num_humans={num_humans!r} must be an integer >= 1")
    return _CLASSES[method](series, gamma=gamma, **resolved)  # type: ignore[arg-type]
