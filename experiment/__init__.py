"""Experiments on top of the learner, the shapers and the recorder.

* :mod:`crowdnav_pz.experiment.shapers`: the shapers a run's settings name;
* :mod:`crowdnav_pz.experiment.trained_runs`: a trained run loaded for use (policies, shaper state);
* :mod:`crowdnav_pz.experiment.recording`: recordings during training and of a trained run;
* the paper's experiment (``crowdnav-pz reproduce``):
  :mod:`~crowdnav_pz.experiment.methods` (the methods compared),
  :mod:`~crowdnav_pz.experiment.plan` (its settings and directory, resume),
  :mod:`~crowdnav_pz.experiment.backends` (learnings on local processes or Ray),
  :mod:`~crowdnav_pz.experiment.statistics` (curves, means, standard errors),
  :mod:`~crowdnav_pz.experiment.reports` (tables, JSON, plots) and
  :mod:`~crowdnav_pz.experiment.runner` (:func:`~crowdnav_pz.experiment.runner.run_experiment`).

It imports :mod:`crowdnav_pz.agents`, :mod:`crowdnav_pz.shaping` and :mod:`crowdnav_pz.viz`;
the command line sits on top of it.
"""
