"""Reward shaping from subgoals: potential-based shaping, subgoals, DTA and NRS.

Potential-based shaping adds ``F(s, s') = gamma Phi(s') - Phi(s)`` to the reward the learner
trains on (never to the reported return). The pieces, each in a small module:

* :mod:`crowdnav_pz.shaping.subgoals`: the paper's subgoal "pass behind the human" as pure, batched
  predicates on observations (:func:`behind_angle`, :func:`behind_human`, :class:`Subgoal`);
* :mod:`crowdnav_pz.shaping.series`: subgoal series, chains and DAGs, their abstract states
  (:class:`SubgoalSeries`, :func:`default_series`);
* :mod:`crowdnav_pz.shaping.potential`: the pure shaping term :func:`shaping_term`;
* :mod:`crowdnav_pz.shaping.base`: the shaper lifecycle and the ``none`` method (:class:`NoShaper`);
* :mod:`crowdnav_pz.shaping.dta`: SARSA-RS with subgoal-based dynamic trajectory aggregation
  (:class:`DTAShaper`, Algorithm 1 of the paper);
* :mod:`crowdnav_pz.shaping.nrs`: naive reward shaping (:class:`NRSShaper`);
* :mod:`crowdnav_pz.shaping.factory`: :func:`make_shaper` by name, :data:`SHAPING_OPTIONS`.

Quick start::

    from crowdnav_pz.shaping import make_shaper
    shaper = make_shaper("dta", gamma=0.9 ** 0.25, num_humans=1)
    shaper.reset(obs)
    f = shaper.step(obs, reward, next_obs, done, outcome=outcome_or_none)
    shaper.end_episode(outcome)

Depends on numpy and ``crowdnav_pz`` only (no torch, no ``agents``).
"""

from crowdnav_pz.shaping.base import PHASES, NoShaper, SeriesShaper
from crowdnav_pz.shaping.dta import DTAShaper
from crowdnav_pz.shaping.factory import (
    RECORDED_WHEN_SET,
    RECORDED_WHEN_SET_BY_METHOD,
    SERIES_OPTIONS,
    SHAPING_METHODS,
    SHAPING_OPTION_HELP,
    SHAPING_OPTIONS,
    make_shaper,
    resolve_options,
)
from crowdnav_pz.shaping.nrs import NRSShaper
from crowdnav_pz.shaping.potential import shaping_term
from crowdnav_pz.shaping.series import MAX_ABSTRACT_STATES, SubgoalSeries, default_series
from crowdnav_pz.shaping.subgoals import (
    ANGLE_TOLERANCE_DEG,
    CONE_HIGH_DEG,
    CONE_LOW_DEG,
    Subgoal,
    behind_angle,
    behind_human,
    behind_human_subgoal,
    in_cone,
)

__all__ = [
    "ANGLE_TOLERANCE_DEG",
    "CONE_HIGH_DEG",
    "CONE_LOW_DEG",
    "MAX_ABSTRACT_STATES",
    "PHASES",
    "RECORDED_WHEN_SET",
    "RECORDED_WHEN_SET_BY_METHOD",
    "SERIES_OPTIONS",
    "SHAPING_METHODS",
    "SHAPING_OPTIONS",
    "SHAPING_OPTION_HELP",
    "DTAShaper",
    "NRSShaper",
    "NoShaper",
    "SeriesShaper",
    "Subgoal",
    "SubgoalSeries",
    "behind_angle",
    "behind_human",
    "behind_human_subgoal",
    "default_series",
    "in_cone",
    "make_shaper",
    "resolve_options",
    "shaping_term",
]
