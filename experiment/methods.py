"""The methods of the paper's experiment: names, display labels and the paper's numbers.

A method is a shaping method (:data:`crowdnav_pz.shaping.SHAPING_METHODS`) with some of its
boolean options switched to the opposite of their default. Its name is the shaping method
followed by ``+option`` per switched option: ``none``, ``dta``, ``dta+update_on_failure``.
Options may be given in any order; the canonical name lists them in the order of
:data:`crowdnav_pz.shaping.SHAPING_OPTIONS` (``dta+shape_lookahead+update_on_failure`` is
``dta+update_on_failure+shape_lookahead``).

* :data:`PAPER_METHODS`: CADRL (``none``), CADRL+DTA (``dta``), CADRL+NRS (``nrs``);
* :data:`ABLATION_METHODS`: DTA with one open-point option switched each (``--ablation``);
* :data:`PAPER_RESULTS`: the paper's table, per method: success rate and collision rate
  (fractions of test episodes), navigation time (s) and total reward (discounted, unshaped).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from crowdnav_pz.shaping import SHAPING_METHODS, SHAPING_OPTIONS, resolve_options

PAPER_METHODS: tuple[str, ...] = ("none", "dta", "nrs")
"""The paper's three methods: CADRL, CADRL+DTA, CADRL+NRS."""
ABLATION_OPTIONS: tuple[str, ...] = tuple(
    name for name, default in SHAPING_OPTIONS["dta"].items() if isinstance(default, bool)
)
"""DTA's open-point options (SPEC "Shaping"), each switched in one ``--ablation`` method."""
ABLATION_METHODS: tuple[str, ...] = tuple(f"dta+{name}" for name in ABLATION_OPTIONS)
"""The methods ``--ablation`` adds: ``dta+update_on_failure`` and so on."""
PAPER_RESULTS: Mapping[str, Mapping[str, float]] = {
    method: dict(
        zip(("success_rate", "navigation_time", "collision_rate", "total_reward"), row, strict=True)
    )
    for method, row in (
        ("dta", (0.5, 17.2, 0.0, 0.19)),
        ("none", (0.4, 18.4, 0.0, 0.17)),
        ("nrs", (0.1, 22.7, 0.0, 0.04)),
    )
}
"""The paper's table (success rate, navigation time in s, collision rate, total reward)."""

_LABELS = {"none": "CADRL", "dta": "CADRL+DTA", "nrs": "CADRL+NRS"}


@dataclass(frozen=True)
class Method:
    """A method of the experiment: a shaping method with some boolean options switched."""

    shaping: str
    """The shaping method (``none``, ``dta`` or ``nrs``)."""
    switched: tuple[str, ...] = ()
    """Boolean options of ``shaping`` set to the opposite of their default, in table order."""

    @property
    def name(self) -> str:
        """``shaping`` then ``+option`` per switched option, e.g. ``dta+shape_lookahead``."""
        return "+".join((self.shaping, *self.switched))

    @property
    def label(self) -> str:
        """Display name: ``CADRL``, ``CADRL+DTA``, ``CADRL+DTA (shape_lookahead)``."""
        base = _LABELS.get(self.shaping, self.shaping)
        return f"{base} ({', '.join(self.switched)})" if self.switched else base

    @property
    def shaping_options(self) -> dict[str, object]:
        """The method's full, resolved option set (as a run's ``config.json`` records it)."""
        defaults = SHAPING_OPTIONS[self.shaping]
        return resolve_options(self.shaping, {name: not defaults[name] for name in self.switched})


def parse_method(name: str) -> Method:
    """The method named ``shaping[+option...]``; a ``ValueError`` naming it when unknown."""
    if not isinstance(name, str):
        raise ValueError(f"method {name!r} must be a string")
    shaping, *options = name.strip().split("+")
    accepted = ", ".join((*PAPER_METHODS, *ABLATION_METHODS))
    if shaping not in SHAPING_METHODS:
        raise ValueError(
            f"method {name!r} is unknown; accepted: {accepted} (or METHOD+OPTION for another "
            "boolean shaping option)"
        )
    flags = [key for key, value in SHAPING_OPTIONS[shaping].items() if isinstance(value, bool)]
    for option in options:
        if option not in flags:
            raise ValueError(
                f"method {name!r}: {option!r} is not a boolean option of {shaping!r}; accepted: "
                f"{', '.join(flags) if flags else 'none'}"
            )
    if len(set(options)) != len(options):
        raise ValueError(f"method {name!r} switches an option twice")
    return Method(shaping, tuple(option for option in flags if option in options))


def method_label(name: str) -> str:
    """Display name of a method name (the name itself when it is not a method)."""
    try:
        return parse_method(name).label
    except ValueError:
        return name
