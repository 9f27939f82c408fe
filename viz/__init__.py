"""Recording and plots: rerun ``.rrd`` streams of episodes, learning curves.

* :mod:`crowdnav_pz.viz.recorder`: :class:`RecordingWrapper`, a PettingZoo parallel wrapper that
  logs every episode (trajectories, goals, the subgoal cone, rewards, annotations) to an explicit
  ``rerun.RecordingStream``;
* :mod:`crowdnav_pz.viz.rrd`: :func:`recording_file` / :func:`recorded_env` (atomic ``.rrd``
  writing, live viewer options), :func:`inspect_recording` (read a file back with ``RrdReader``);
* :mod:`crowdnav_pz.viz.blueprint`: the default blueprint; :mod:`crowdnav_pz.viz.scene`: the pure
  scene geometry.

Depends on ``crowdnav_pz``, ``shaping`` (the cone's definition), rerun-sdk and numpy; never on
torch or ``agents``.
"""
