"""Experiments on top of the learner, the shapers and the recorder.

* :mod:`crowdnav_pz.experiment.shapers`: the shapers a run's settings name;
* :mod:`crowdnav_pz.experiment.runs`: a trained run loaded for use (policies, shaper state);
* :mod:`crowdnav_pz.experiment.recording`: recordings during training and of a trained run.

It imports :mod:`crowdnav_pz.agents`, :mod:`crowdnav_pz.shaping` and :mod:`crowdnav_pz.viz`;
the command line sits on top of it.
"""
