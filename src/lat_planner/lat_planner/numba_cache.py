"""Where numba keeps its compiled kernels: a user cache folder, never the source tree.

numba writes the cache of an ``@njit(cache=True)`` kernel beside its source file
unless ``NUMBA_CACHE_DIR`` says otherwise, which put ``*.nbi``/``*.nbc`` files into
``src/`` (and into ``install/`` for an installed copy). Every package of the workspace
calls :func:`use_user_cache_dir` in its ``__init__``, so any process that reaches a
kernel has set it before numba is imported: ``$NUMBA_CACHE_DIR`` if set, else
``$XDG_CACHE_HOME/lat_tuning/numba``, else ``~/.cache/lat_tuning/numba``.
``make clean-numba`` removes that folder.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV = "NUMBA_CACHE_DIR"


def user_cache_dir() -> Path:
    """The folder numba's cache goes to (module docstring's rule)."""
    if os.environ.get(ENV):
        return Path(os.environ[ENV])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "lat_tuning" / "numba"


def use_user_cache_dir() -> Path:
    """Set ``NUMBA_CACHE_DIR`` (if unset) for this process and its children; the folder."""
    folder = user_cache_dir()
    os.environ.setdefault(ENV, str(folder))
    return folder
