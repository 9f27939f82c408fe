"""Test-wide settings: hypothesis runs derandomized, so CI sees the same examples every time.

``HYPOTHESIS_PROFILE=explore pytest`` draws fresh random examples instead (to hunt for bugs).
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("explore", derandomize=False, deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
