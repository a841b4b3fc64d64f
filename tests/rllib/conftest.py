"""tests/rllib need Ray RLlib (the ``rllib`` extra, in its own virtualenv: ray pins gymnasium).

Without ray every test here is skipped; ``.ci/run`` runs them in their own virtualenv when
``CARFORMATION_CI_RLLIB=1`` (see docs/scaling.md).
"""

from __future__ import annotations

import os

# Ray's usage statistics stay off for the Ray instances these tests start.
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
