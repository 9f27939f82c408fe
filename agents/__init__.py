"""Policies for crowdnav-pz agents: ORCA (and, later, CADRL and training)."""
