"""The agents of crowdnav-pz, by job (none of them is imported by ``import crowdnav_pz``).

* :mod:`crowdnav_pz.agents.policies`: what decides an action, the one :class:`Policy` interface
  and :class:`PolicyDriver` (``driver``), the registry of fixed policies by name (``registry``),
  ORCA (``orca/``), straight to the goal (``linear``), CADRL (``cadrl``, ``rotation``) and its
  value networks (``networks``, ``mlp``);
* :mod:`crowdnav_pz.agents.views`: the Gymnasium views of the parallel env, one world
  (``envs``: RobotNav, HumanNav) and ``N`` worlds (``vector_envs``);
* :mod:`crowdnav_pz.agents.training`: learning CADRL, the settings (``settings``, ``presets``),
  playing episodes (``play``), the learner (``learner``, ``sgd``, ``replay``), the run directory
  (``rundir``), evaluation and the training loop (``train``).

The modules directly in this package (``crowdnav_pz.agents.cadrl``, ``.config``, ``.train``, ...,
and ``crowdnav_pz.agents.orca``) are the paths these modules had before the split; each
re-exports the public names of its new module.
"""
