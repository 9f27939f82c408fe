"""Policies: what decides an agent's action from its observation.

This package's own names are those of :mod:`~crowdnav_pz.agents.policies.driver` (the one
:class:`Policy` interface, :func:`make_policy`, :func:`load_policy`, :data:`POLICY_NAMES`,
:class:`PolicyDriver`), so ``from crowdnav_pz.agents.policies import PolicyDriver`` reads as it
did when this was one module. The policies themselves: :mod:`~crowdnav_pz.agents.policies.orca`
(ORCA, the humans' default), :mod:`~crowdnav_pz.agents.policies.linear` (straight to the goal),
:mod:`~crowdnav_pz.agents.policies.cadrl` (the learned robot, with
:mod:`~crowdnav_pz.agents.policies.rotation` and the value networks of
:mod:`~crowdnav_pz.agents.policies.networks` and :mod:`~crowdnav_pz.agents.policies.mlp`);
:mod:`~crowdnav_pz.agents.policies.registry` names the fixed ones. Importing this package imports
neither ORCA nor torch.
"""

from crowdnav_pz.agents.policies import driver
from crowdnav_pz.agents.policies.driver import *  # noqa: F403

__all__ = list(driver.__all__)
