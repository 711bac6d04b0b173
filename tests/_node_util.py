"""Skip reasons of the tests that need Node.js, the npm test clients or chromium: each names what to install.

pytest prints them in the summary (``-ra`` is in the project's addopts), so a fresh machine's run says which
one step is missing instead of only counting skips.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

NODE_DIR = Path(__file__).parent / "node"
CHROMIUM = os.environ.get("HRIEVAL_CHROMIUM", "/usr/bin/chromium")
NPM_STEP = "npm ci --prefix tests/node"


def node_skip_reason(*packages: str) -> str | None:
    """Why a test needing node and the npm ``packages`` of tests/node cannot run here, or None."""
    if shutil.which("node") is None:
        return f"needs Node.js: apt-get install nodejs npm && {NPM_STEP}"
    missing = [p for p in packages if not (NODE_DIR / "node_modules" / p).is_dir()]
    if missing:
        return f"needs the npm test clients ({', '.join(missing)} not in tests/node/node_modules): {NPM_STEP}"
    return None


def chromium_skip_reason() -> str | None:
    """Why a browser test cannot run here (chromium, node, playwright-core), or None."""
    if not Path(CHROMIUM).exists():
        return f"needs chromium at {CHROMIUM}: apt-get install chromium (or set HRIEVAL_CHROMIUM to its path)"
    return node_skip_reason("playwright-core")
