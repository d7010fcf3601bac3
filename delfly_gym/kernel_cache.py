"""Where numba caches the compiled kernels: a directory keyed by a digest of the source.

numba checks a cached kernel against its own source file only, yet the kernels read layout
constants from other modules (a state column declared in ``plant/dynamics.py`` and read in
``envs/kernels.py``): after editing such a constant, numba's default cache silently loads code
compiled with the old value. Here every package that compiles kernels points numba's cache
(``numba.config.CACHE_DIR``) at a directory named after a SHA-256 of all its source files (and
those of the packages it reads constants from) before its kernels are declared, so any edit
of the source recompiles, once, everything that may depend on it.

The root is ``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/delfly_gym/numba`` (default
``~/.cache/delfly_gym/numba``); the newest :data:`KEEP` source versions are kept there.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections.abc import Sequence
from importlib.util import find_spec
from pathlib import Path

import numba

KEEP = 6
_ROOT_ENV = os.environ.get("NUMBA_CACHE_DIR")


def cache_root() -> Path:
    """The directory under which each source version gets its kernel cache."""
    if _ROOT_ENV:
        return Path(_ROOT_ENV)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "delfly_gym" / "numba"


def source_digest(packages: Sequence[str]) -> str:
    """SHA-256 (hex, 16 characters) of the ``.py`` files of ``packages`` (importable names),
    path and content, in a fixed order."""
    h = hashlib.sha256()
    for name in packages:
        spec = find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise ValueError(f"packages must name importable packages, got {name!r}")
        root = Path(next(iter(spec.submodule_search_locations)))
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root.parent)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def use_source_keyed_cache(packages: Sequence[str]) -> Path:
    """Point numba's cache at the directory of the current source of ``packages`` (created if
    missing, older versions beyond :data:`KEEP` removed); returns it. Call before the
    package's ``@njit(cache=True)`` functions are declared: numba binds a function's cache
    location when it is declared."""
    root = cache_root()
    path = root / source_digest(packages)
    try:
        path.mkdir(parents=True, exist_ok=True)
        os.utime(path)
        versions = sorted((p for p in root.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
        for old in versions[KEEP:]:
            shutil.rmtree(old, ignore_errors=True)
    except OSError:  # a read-only home: numba falls back to its own locations
        return path
    numba.config.CACHE_DIR = str(path)
    return path
