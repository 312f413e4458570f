"""numba's compile cache for the cores, in a folder named after their sources.

numba keys a cached function by its own file only: after an edit of the rules
kernel, a function of another module that calls it (the learner's decision, the
experiment's loop) would still load the copy it was compiled with, and after an
edit of the field's geometry or the action codes every function that compiles
them in as constants would. Every core decorates with :func:`njit`, which points
numba's cache at ``<base>/<fingerprint>``, the fingerprint being a hash of every
source file of the packages in :data:`PACKAGES`: an edit anywhere is a new
folder, so nothing stale can load, in the experiment, the nodes and the tests
alike. ``<base>`` is ``$NUMBA_CACHE_DIR`` if the user set it, else
``$XDG_CACHE_HOME/cbharl/numba`` (``~/.cache/cbharl/numba``). Old folders are
left for the user to delete (two checkouts share the base).

Importing this module sets ``numba.config.CACHE_DIR`` (before any core's
decorator runs, because the cores import :func:`njit` from here).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import pathlib

import numba

#: The packages whose compiled functions call one another or compile in each other's constants.
PACKAGES = ("cbharl_framework", "cbharl_sim", "cbharl_cbr", "cbharl_agents")
_USER_CACHE_DIR = os.environ.get("NUMBA_CACHE_DIR", "")


def sources_fingerprint() -> str:
    """A hash of every ``.py`` file of :data:`PACKAGES` found on the path (their content, in a fixed order)."""
    digest = hashlib.sha256()
    for package in PACKAGES:
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            continue
        for folder in spec.submodule_search_locations:
            for path in sorted(pathlib.Path(folder).resolve().rglob("*.py")):
                digest.update(f"{package}/{path.relative_to(pathlib.Path(folder).resolve())}\0".encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_dir() -> pathlib.Path:
    """Where the cores' compiled code is cached for the sources as they are now."""
    base = pathlib.Path(_USER_CACHE_DIR) if _USER_CACHE_DIR else pathlib.Path(
        os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache") / "cbharl" / "numba"
    return base / sources_fingerprint()


numba.config.CACHE_DIR = str(cache_dir())

#: ``numba.njit(cache=True)``, with the cache above: the decorator of every compiled function of the cores.
njit = functools.partial(numba.njit, cache=True)
