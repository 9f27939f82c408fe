"""The ``crowdnav-pz`` command line: orchestration on top of every other package."""
