"""Keep numba's on-disk cache consistent with the sources.

numba checks a cached function against its own file only, so a kernel that inlines another module's
kernel (the episode loop inlines the learner, which inlines the hash functions) would keep running
the old code after that other module is edited.  Once per process this hashes every source file of
the packages that hold compiled code, and when the digest differs from the one recorded beside the
cache, removes those packages' cache files so that numba recompiles them.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("features", "agents", "envs", "trials", "experiments", "benchmarks")
_STAMP = ROOT / "features" / "__pycache__" / "jit-sources.sha256"


def refresh() -> None:
    digest = hashlib.sha256()
    for package in PACKAGES:
        for path in sorted((ROOT / package).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    current = digest.hexdigest()
    try:
        if _STAMP.read_text() == current:
            return
    except OSError:
        pass
    try:
        for package in PACKAGES:
            for cached in (ROOT / package / "__pycache__").glob("*.nb[ic]"):
                cached.unlink(missing_ok=True)
        _STAMP.parent.mkdir(exist_ok=True)
        _STAMP.write_text(current)
    except OSError:
        pass  # a read-only install: numba then caches elsewhere or not at all, and nothing is stale here
