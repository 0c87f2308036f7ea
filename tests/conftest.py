"""Settings of the whole test run.

One compile cache for every test (``EFCLAB_CACHE``), never the user's: a folder beside the tests that persists
between runs (compiling the closed loops takes minutes on a new machine) and is ignored by git. Set before any
efclab import, so spawned worker processes inherit it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

TEST_CACHE = Path(__file__).resolve().parent.parent / ".test-cache" / "efclab"
os.environ["EFCLAB_CACHE"] = str(TEST_CACHE)

# The report tests' helpers (tests/reports/reports_testkit.py) are shared with tests/test_pipeline.py.
sys.path.insert(0, str(Path(__file__).resolve().parent / "reports"))
