"""What ``crowdnav-pz diagnose`` writes and its defaults, without the diagnosis's imports
(torch, matplotlib), so that the command line's ``--help`` answers at once."""

DIAGNOSIS_FILES: tuple[str, ...] = ("value_maps.png", "outcomes.png", "diagnosis.json")
"""What :func:`crowdnav_pz.experiment.diagnosis.diagnose_run` writes."""
RESOLUTION = 81
"""Default grid points per axis of the value maps."""
WINDOW = 50
"""Default running-share window of ``outcomes.png`` (RL episodes)."""
