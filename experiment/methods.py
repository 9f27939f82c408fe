"""The methods of the paper's experiment: names, display labels and the paper's numbers.

A method is a shaping method (:data:`crowdnav_pz.shaping.SHAPING_METHODS`) with some of its
boolean options switched to the opposite of their value (the default, or the experiment's preset's
value) and some numeric options set. Its name is the shaping method followed by ``+option`` per
switched option and ``+option=value`` per set one: ``none``, ``dta``, ``dta+update_on_failure``,
``dta+gamma_v=0.9``. Options may be given in any order; the canonical name lists them in the
order of :data:`crowdnav_pz.shaping.SHAPING_OPTIONS` (``dta+shape_lookahead+update_on_failure``
is ``dta+update_on_failure+shape_lookahead``).

* :data:`PAPER_METHODS`: CADRL (``none``), CADRL+DTA (``dta``), CADRL+NRS (``nrs``);
* :data:`ABLATION_METHODS`: DTA with one open-point option switched each (``--ablation``);
* :data:`PAPER_RESULTS`: the paper's table, per method: success rate and collision rate
  (fractions of test episodes), navigation time (s) and total reward (discounted, unshaped).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from crowdnav_pz.shaping import SERIES_OPTIONS, SHAPING_METHODS, SHAPING_OPTIONS, resolve_options

PAPER_METHODS: tuple[str, ...] = ("none", "dta", "nrs")
"""The paper's three methods: CADRL, CADRL+DTA, CADRL+NRS."""
ABLATION_OPTIONS: tuple[str, ...] = tuple(
    name
    for name, default in SHAPING_OPTIONS["dta"].items()
    if isinstance(default, bool) and name not in SERIES_OPTIONS
)
"""DTA's boolean options (the paper's open points and ``learn_from_demonstrations``), each
switched in one ``--ablation`` method; not ``chain_subgoals``, which changes nothing with the
paper's one human (``dta+chain_subgoals`` names that method where there are several)."""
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

_LABELS = {
    "none": "CADRL",
    "dta": "CADRL+DTA",
    "nrs": "CADRL+NRS",
    "distance": "CADRL+goal distance",
}


@dataclass(frozen=True)
class Method:
    """A method of the experiment: a shaping method with some boolean options switched."""

    shaping: str
    """The shaping method (``none``, ``dta`` or ``nrs``)."""
    switched: tuple[str, ...] = ()
    """Boolean options of ``shaping`` set to the opposite of their value, in table order."""
    values: tuple[tuple[str, float], ...] = ()
    """Numeric options of ``shaping`` set to a value, ``(option, value)`` in table order."""

    @property
    def parts(self) -> tuple[str, ...]:
        """``option`` per switched option and ``option=value`` per set one, in table order."""
        values = dict(self.values)
        return tuple(
            name if name in self.switched else f"{name}={values[name]!r}"
            for name in SHAPING_OPTIONS[self.shaping]
            if name in self.switched or name in values
        )

    @property
    def name(self) -> str:
        """``shaping`` then ``+option`` per switched option and ``+option=value`` per set
        one, e.g. ``dta+shape_lookahead``, ``dta+gamma_v=0.9``."""
        return "+".join((self.shaping, *self.parts))

    @property
    def label(self) -> str:
        """Display name: ``CADRL``, ``CADRL+DTA``, ``CADRL+DTA (shape_lookahead)``."""
        return self.label_over({})

    def label_over(self, base: Mapping[str, object]) -> str:
        """Display name on top of ``base`` (a preset's options, as :meth:`options_over`): a
        switched option that ends up off reads ``option off``, e.g. ``CADRL+DTA
        (learn_from_demonstrations off)`` under a preset that turns it on."""
        resolved = {**SHAPING_OPTIONS[self.shaping], **self.options_over(base)}
        parts = [
            part if part not in self.switched or resolved[part] else f"{part} off"
            for part in self.parts
        ]
        name = _LABELS.get(self.shaping, self.shaping)
        return f"{name} ({', '.join(parts)})" if parts else name

    @property
    def shaping_options(self) -> dict[str, object]:
        """The method's full, resolved option set (as a run's ``config.json`` records it)."""
        return self.options_over({})

    def options_over(self, base: Mapping[str, object]) -> dict[str, object]:
        """The method's resolved options on top of ``base`` (a preset's options of this
        shaping method): a switched option is the opposite of its value there (else of its
        default), a set one takes its value."""
        current = {**SHAPING_OPTIONS[self.shaping], **base}
        flipped = {name: not current[name] for name in self.switched}
        return resolve_options(self.shaping, {**base, **flipped, **dict(self.values)})


def parse_method(name: str) -> Method:
    """The method named ``shaping[+option...]``; a ``ValueError`` naming it when unknown."""
    if not isinstance(name, str):
        raise ValueError(f"method {name!r} must be a string")
    shaping, *options = name.strip().split("+")
    accepted = ", ".join((*PAPER_METHODS, *ABLATION_METHODS))
    if shaping not in SHAPING_METHODS:
        raise ValueError(
            f"method {name!r} is unknown; accepted: {accepted} (or METHOD+OPTION for another "
            "boolean shaping option, METHOD+OPTION=NUMBER for a numeric one)"
        )
    accepted_options = SHAPING_OPTIONS[shaping]
    flags = [key for key, value in accepted_options.items() if isinstance(value, bool)]
    numbers = [key for key in accepted_options if key not in flags]
    switched: list[str] = []
    values: dict[str, float] = {}
    for option in options:
        key, equals, text = option.partition("=")
        if equals:
            if key not in numbers:
                raise ValueError(
                    f"method {name!r}: {key!r} is not a numeric option of {shaping!r}; "
                    f"accepted: {', '.join(numbers) if numbers else 'none'}"
                )
            try:
                value = float(text)
            except ValueError:
                raise ValueError(f"method {name!r}: {option!r} needs a number after '='") from None
            try:
                resolve_options(shaping, {key: value})  # its range, named
            except ValueError as error:
                raise ValueError(f"method {name!r}: {error}") from None
            if key in values:
                raise ValueError(f"method {name!r} sets {key!r} twice")
            values[key] = value
            continue
        if option not in flags:
            raise ValueError(
                f"method {name!r}: {option!r} is not a boolean option of {shaping!r}; accepted: "
                f"{', '.join(flags) if flags else 'none'}"
                + (f" (or OPTION=NUMBER for {', '.join(numbers)})" if numbers else "")
            )
        switched.append(option)
    if len(set(switched)) != len(switched):
        raise ValueError(f"method {name!r} switches an option twice")
    return Method(
        shaping,
        tuple(option for option in flags if option in switched),
        tuple((key, values[key]) for key in numbers if key in values),
    )


def method_label(name: str) -> str:
    """Display name of a method name (the name itself when it is not a method)."""
    try:
        return parse_method(name).label
    except ValueError:
        return name
