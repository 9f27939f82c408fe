"""Training CADRL: settings, episodes, the learner, the run directory, evaluation, the loop.

:mod:`~crowdnav_pz.agents.training.settings` (:class:`TrainConfig` and what derives from it
alone) with :mod:`~crowdnav_pz.agents.training.presets`;
:mod:`~crowdnav_pz.agents.training.play` (one episode of the parallel env played and recorded);
:mod:`~crowdnav_pz.agents.training.learner` (imitation and reinforcement learning) on
:mod:`~crowdnav_pz.agents.training.sgd` and :mod:`~crowdnav_pz.agents.training.replay`;
:mod:`~crowdnav_pz.agents.training.rundir` (the run directory's files);
:mod:`~crowdnav_pz.agents.training.evaluation`; :mod:`~crowdnav_pz.agents.training.train` (the
loop: ``crowdnav-pz train``); :mod:`~crowdnav_pz.agents.training.progress` (progress bars).
"""
