"""``crowdnav_pz.experiment.runs``, the path of :mod:`crowdnav_pz.experiment.trained_runs` before
``agents/`` was split by job: its public names, re-exported."""

from crowdnav_pz.experiment.trained_runs import *  # noqa: F403
