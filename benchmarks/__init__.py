"""Micro-benchmarks of crowdnav-pz hot paths (run a module with ``python -m benchmarks.<name>``)."""
