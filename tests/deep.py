"""The test profile: ``EVTHERM_DEEP=1`` runs the deep profile (docs/testing.md).

Import it as ``from deep import DEEP`` (not from ``conftest``: with several conftest files in
the tree, ``import conftest`` picks whichever was loaded first). Mark a test
``@pytest.mark.deep`` to run it only in the deep profile; keep a cheaper version of what it
checks in the default run.
"""

from __future__ import annotations

import os

DEEP = bool(os.environ.get("EVTHERM_DEEP"))
DEEP_REASON = "deep profile only: set EVTHERM_DEEP=1 (docs/testing.md, 'Deep profile')"
