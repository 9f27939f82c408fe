"""Micro-benchmarks of crowdnav-pz hot paths (run a module with ``python -m
crowdnav_pz.benchmarks.<name>``)."""
