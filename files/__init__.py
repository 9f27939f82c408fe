"""Crash-safe files, shared by training, recordings, the experiment runner and the benchmarks.

* :mod:`crowdnav_pz.files.atomic`: atomic writes (temporary sibling, fsync, rename), appends,
  output-directory checks, stale temporaries;
* :mod:`crowdnav_pz.files.checked_json`: JSON with a checksum, refused when damaged;
* :mod:`crowdnav_pz.files.manifest`: a folder's SHA-256 manifest, checked before loading a
  checkpoint whose reader runs code (RLlib's pickles);
* :mod:`crowdnav_pz.files.faults`: named fault points for crash tests
  (``CROWDNAV_PZ_FAULT``).

Standard library only: the env does not use it, and nothing here imports numpy or torch.
"""
