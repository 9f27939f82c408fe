"""Named presets of a learning's settings: ``paper`` (the defaults) and ``robust``.

A preset is a set of :class:`~crowdnav_pz.agents.training.settings.TrainConfig` settings and, per
shaping method, shaping options; explicit settings win over it. Its name is recorded in the run's
``config.json`` (``preset``; left out for ``paper``, so the paper's run files are unchanged).

* ``paper``: the paper's protocol exactly (every default of :class:`TrainConfig` and of the
  shaping methods).
* ``robust``: the project's recommendation, chosen by measurement (10 learnings per method,
  paired by seed; ``docs/results/README.md``):

  - ``il_scenario="circle_crossing"``: imitation from demonstrations with random human starts.
    In the paper's world all 300 demonstrations are one and the same trajectory; the value
    network then extrapolates badly off it and the greedy robot of most seeds walks away from
    its goal, never succeeds and (as CrowdNav stores only successes and collisions) never
    learns. With varied demonstrations all 10 learnings of CADRL and of CADRL+DTA learn the
    paper's world (greedy success 1.0; ``docs/results/robust``).
  - DTA: ``gamma_v`` equal to the learner's per-step discount ``gamma^(dt v_pref)`` (the
    paper's 0.9 per step bounds ``V(z)`` by about 0.02, so ``F ~ 1e-3``), ``alpha_v = 0.1``
    and ``learn_from_demonstrations`` (``V`` learned from the demonstrations before RL, so the
    shaping acts from the first RL episode). Measured: DTA is not detected better than CADRL
    under this preset, nor is any of these settings taken back
    (``docs/results/robust_ablation``): the base learner already succeeds from its first RL
    episode.

The shaping options are plain values here (this package does not import the shaping package);
the caller resolves them (:func:`crowdnav_pz.shaping.resolve_options`) with its own options
on top: :func:`preset_shaping_options`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

STEP_DISCOUNT = "step_discount"
"""A shaping option value that stands for the learner's per-step discount ``gamma^(dt v_pref)``."""


@dataclass(frozen=True)
class Preset:
    """One preset: training settings and per-method shaping options."""

    name: str
    """Its name, as ``--preset`` takes it."""
    summary: str
    """One line for ``--help``."""
    train: Mapping[str, Any] = field(default_factory=dict)
    """:class:`~crowdnav_pz.agents.training.settings.TrainConfig` fields it sets."""
    shaping: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Per shaping method, the options it sets (:data:`STEP_DISCOUNT` for ``gamma^(dt
    v_pref)``)."""


PRESETS: Mapping[str, Preset] = MappingProxyType(
    {
        "paper": Preset("paper", "the paper's protocol: every default"),
        "robust": Preset(
            "robust",
            "demonstrations from random human starts (il_scenario=circle_crossing); DTA with "
            "gamma_v = the learner's step discount, alpha_v=0.1, V learned from the "
            "demonstrations",
            train=MappingProxyType({"il_scenario": "circle_crossing"}),
            shaping=MappingProxyType(
                {
                    "dta": MappingProxyType(
                        {
                            "gamma_v": STEP_DISCOUNT,
                            "alpha_v": 0.1,
                            "learn_from_demonstrations": True,
                        }
                    )
                }
            ),
        ),
    }
)
"""The presets by name; ``paper`` first (the default)."""
PRESET_NAMES: tuple[str, ...] = tuple(PRESETS)
"""``paper``, ``robust``."""


def check_preset(name: object) -> Preset:
    """The preset named ``name``; a ``ValueError`` naming it and the accepted ones."""
    if not isinstance(name, str) or name not in PRESETS:
        raise ValueError(f"preset {name!r} is unknown; accepted: {', '.join(PRESET_NAMES)}")
    return PRESETS[name]


def preset_shaping_options(name: str, method: str, step_discount: float) -> dict[str, Any]:
    """The shaping options preset ``name`` sets for ``method`` (plain values, unresolved).

    Args:
        name: a preset name.
        method: a shaping method name (``none``, ``dta``, ``nrs``).
        step_discount: the learner's ``gamma^(dt v_pref)``, for :data:`STEP_DISCOUNT`.
    """
    options = check_preset(name).shaping.get(method, {})
    return {
        option: step_discount if value == STEP_DISCOUNT else value
        for option, value in options.items()
    }
