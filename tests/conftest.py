"""Test-suite settings: numpy's CPU choices pinned as in the ``arfic`` command ([D39]); hypothesis runs
derandomised on CI (CI=true), so a run is reproducible."""

import os

from arfic.core import portable

assert portable.pin(), "numpy loaded before the suite could pin its CPU choices (arfic.core.portable, [D39])"

from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
