"""DTA: SARSA-RS with subgoal-based dynamic trajectory aggregation (Algorithm 1 of the paper).

The potential is a learned table over abstract states: ``Phi(s) = V(z(s))``, where ``z`` is
the set of subgoals achieved so far this episode (:mod:`crowdnav_pz.shaping.series`), so a chain of
``n`` subgoals has ``n + 1`` values ``V(z_0) .. V(z_n)``, all 0 at the start of learning.

Per step ``s -> s'`` with env reward ``r`` (``z`` the abstract state of ``s``, ``z'`` that of
``s'``), in this order:

1. ``F = gamma V(z') - V(z)`` with ``V`` as it was before any update of this step, every step
   (``F = (gamma - 1) V(z)`` when ``z' = z``). ``gamma`` is the learner's per-step discount.
   Under ``zero_terminal_potential`` a terminal ``s'`` has potential 0: ``F = -V(z)``.
2. ``r_h += gamma_v^k r`` and then ``k += 1``.
3. If ``s'`` achieves a subgoal (``z' != z``) and the episode goes on:
   ``V(z) += alpha_v (r_h + gamma_v^k V(z') - V(z))``; then ``r_h = 0``, ``k = 0``, ``z = z'``.
4. On the final step (the update waits for the outcome, see :mod:`crowdnav_pz.shaping.base`):

   * success: ``V(z) += alpha_v (r_h - V(z))`` (the goal is terminal, its reward is in
     ``r_h``), whether or not ``s'`` also achieves a subgoal;
   * collision or timeout with ``update_on_failure``: the same update (terminal value 0);
   * collision or timeout without it (the paper): no update, unless ``s'`` achieves a
     subgoal, which gets the subgoal update of 3 (Algorithm 1 tests ``s' = sg_{i+1}`` on
     every step, terminal or not);

   then ``r_h = 0``, ``k = 0``, ``z = z'``.

The ``r_h`` / ``k`` convention (the SMDP reading). ``r_h = sum_{i=0}^{k-1} gamma_v^i r_i``
over the ``k`` steps since entering ``z``, *including* the step that leaves ``z``; ``k`` is
the number of those steps, so the target ``r_h + gamma_v^k V(z')`` is the paper's SMDP value
``sum_{i<k} gamma^i r_{t+1+i} + gamma^k V(z')``. Read literally, Algorithm 1's pseudo-code
orders things differently: it increments ``t`` before testing the subgoal, resets
``r_h, t = 0`` inside the test and only then adds ``gamma^t r``, so the reward of the step that
achieves a subgoal is credited to the *next* abstract state's ``r_h`` (with exponent 0), every
other reward gets exponents starting at 1, and the goal target ``r_h + gamma_v^t r`` uses yet
another exponent. We follow the SMDP definition the paper states in its text.

``gamma_v`` (0.9 per step, the paper's) is the discount of the abstract SMDP, distinct from
the learner's ``gamma = 0.9 ** (dt v_pref)`` used in ``F``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from crowdnav_pz.shaping.base import SeriesShaper, _check_observation, _check_real
from crowdnav_pz.shaping.potential import check_flag, check_unit_interval
from crowdnav_pz.shaping.series import SubgoalSeries


class DTAShaper(SeriesShaper):
    """SARSA-RS with subgoal-based dynamic trajectory aggregation (see the module docstring).

    Args:
        series: the subgoal series (e.g. :func:`crowdnav_pz.shaping.series.default_series`).
        gamma: the learner's per-step discount in ``(0, 1]``, used in ``F``.
        alpha_v: learning rate of the abstract value table, in ``(0, 1]`` (paper: 0.001).
        gamma_v: per-step discount of the abstract SMDP, in ``(0, 1]`` (paper: 0.9).
        update_on_failure: also update ``V(z)`` towards ``r_h`` (terminal value 0) on a
            collision or timeout (paper: no).
        zero_terminal_potential: the potential of a terminal ``s'`` is 0 (paper: no).
        shape_lookahead: the learner adds ``F`` to its action lookahead through
            :meth:`potential_batch` (paper: no); stored and reported only.
        learn_from_demonstrations: the learner also plays its imitation demonstrations
            through this shaper before RL (:attr:`learns_from_demonstrations`), so that ``V``
            is learned from them (the paper's future work; paper: no); stored and reported
            only.

    Raises:
        ValueError: naming the bad argument, its value and the accepted range.
    """

    method: ClassVar[str] = "dta"

    def __init__(
        self,
        series: SubgoalSeries,
        *,
        gamma: float,
        alpha_v: float = 0.001,
        gamma_v: float = 0.9,
        update_on_failure: bool = False,
        zero_terminal_potential: bool = False,
        shape_lookahead: bool = False,
        learn_from_demonstrations: bool = False,
    ) -> None:
        if not isinstance(series, SubgoalSeries):
            raise ValueError(f"series={series!r} must be a SubgoalSeries")
        super().__init__(series, gamma=gamma)
        self._alpha_v = check_unit_interval("alpha_v", alpha_v)
        self._gamma_v = check_unit_interval("gamma_v", gamma_v)
        self._update_on_failure = check_flag("update_on_failure", update_on_failure)
        self._zero_terminal = check_flag("zero_terminal_potential", zero_terminal_potential)
        self._lookahead = check_flag("shape_lookahead", shape_lookahead)
        self._demonstrations = check_flag("learn_from_demonstrations", learn_from_demonstrations)
        self._values = np.zeros(series.num_states)
        self._r_h = 0.0
        self._k = 0

    # ------------------------------------------------------------------ description
    @property
    def options(self) -> dict[str, object]:
        """``alpha_v``, ``gamma_v``, ``update_on_failure``, ``zero_terminal_potential``,
        ``shape_lookahead``, and ``learn_from_demonstrations`` when set."""
        options: dict[str, object] = {
            "alpha_v": self._alpha_v,
            "gamma_v": self._gamma_v,
            "update_on_failure": self._update_on_failure,
            "zero_terminal_potential": self._zero_terminal,
            "shape_lookahead": self._lookahead,
        }
        if self._demonstrations:  # left out at its default: the paper's records stay as they are
            options["learn_from_demonstrations"] = True
        return options

    @property
    def shape_lookahead(self) -> bool:
        """Whether the learner should add ``F`` to its action lookahead."""
        return self._lookahead

    @property
    def learns_from_demonstrations(self) -> bool:
        """Whether the learner should play its imitation demonstrations through this shaper."""
        return self._demonstrations

    @property
    def values(self) -> np.ndarray:
        """A copy of the table ``V``, float64 ``(num_states,)``, in abstract-state order."""
        return self._values.copy()

    @property
    def accumulated_reward(self) -> float:
        """``r_h``: discounted env reward since entering the current ``z``."""
        return self._r_h

    @property
    def duration(self) -> int:
        """``k``: steps since entering the current ``z``."""
        return self._k

    def share_table(self, owner: DTAShaper) -> None:
        """Use ``owner``'s table ``V`` from now on (the same array): an update by either shaper
        is seen by both. Several worlds then learn one table, each with its own episode (``z``,
        ``r_h``, ``k``), as :class:`crowdnav_pz.integrations.shaping.ShapedRewardVector` does.
        ``load_state_dict`` gives a shaper its own table again.

        Raises:
            ValueError: unless ``owner`` is a DTA shaper with a table of the same size.
        """
        if not isinstance(owner, DTAShaper) or owner._values.shape != self._values.shape:
            raise ValueError(
                f"share_table needs a DTAShaper with {len(self._values)} abstract states, got "
                f"{owner!r}"
            )
        self._values = owner._values

    # ------------------------------------------------------------------ potentials
    def potential(self, observation: np.ndarray) -> float:
        """``Phi(s) = V(z)`` of the current abstract state (the observation is only checked:
        DTA's potential depends on the episode's history through ``z``)."""
        _check_observation("observation", observation)
        return float(self._values[self._z])

    def _candidate_potentials(self, observations: np.ndarray) -> np.ndarray:
        """``V(z'(s'_b))``, ``z'`` from the current ``z`` by
        :meth:`SubgoalSeries.advance_batch`."""
        assert self._series is not None
        return self._values[self._series.advance_batch(self._z, observations)]

    def _zero_terminal_potential(self, outcome: str | None) -> bool:
        return self._zero_terminal

    def _next_potential(self, next_observation: np.ndarray, z_next: int) -> float:
        """``V(z')``."""
        return float(self._values[z_next])

    # ------------------------------------------------------------------ hooks
    def _on_reset(self) -> None:
        self._r_h = 0.0
        self._k = 0

    def _learn(self, reward: float, done: bool, z_next: int) -> None:
        """Steps 2 and 3 of the module docstring (after ``F``, step 1)."""
        z = self._z
        self._r_h = float(self._r_h + self._gamma_v**self._k * reward)
        self._k += 1
        if z_next != z and not done:
            self._update(z, self._r_h + self._gamma_v**self._k * float(self._values[z_next]))
            self._r_h = 0.0
            self._k = 0

    def _terminal_update(self, outcome: str) -> None:
        z, z_next = self._z, self._z_next
        if outcome == "success" or self._update_on_failure:
            self._update(z, self._r_h)
        elif z_next != z:
            self._update(z, self._r_h + self._gamma_v**self._k * float(self._values[z_next]))
        self._r_h = 0.0
        self._k = 0

    def _update(self, z: int, target: float) -> None:
        """``V(z) += alpha_v (target - V(z))``."""
        self._values[z] += self._alpha_v * (target - self._values[z])

    def _value_list(self) -> list[float]:
        return [float(v) for v in self._values]

    def _extra_state(self) -> dict[str, Any]:
        return {"values": self._value_list(), "r_h": self._r_h, "k": self._k}

    def _check_extra_state(self, state: dict[str, Any]) -> None:
        values = state["values"]
        if not isinstance(values, list) or len(values) != len(self._values):
            raise ValueError(
                f"shaper state values must be a list of {len(self._values)} numbers, got {values!r}"
            )
        for value in values:
            _check_real("values[...]", value)
        _check_real("r_h", state["r_h"])
        k = state["k"]
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise ValueError(f"shaper state k={k!r} must be an integer >= 0")

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self._values = np.array(state["values"], dtype=np.float64)
        self._r_h = float(state["r_h"])
        self._k = int(state["k"])
