"""numba's cache of a compiled kernel is keyed on the kernel's own source file only
(its modification time and size), not on the files of the jitted functions it
calls and compiles in: after an edit of ``structured_qp.py`` the block kernel's
cache would run the old callee, silently, until the cache is removed.

So each kernel file that compiles in functions of other files carries a line
``# numba cache key: <digest>`` over those files' sources: an edit of a callee
changes the digest this test expects, the test names the line to write, and
writing it changes the kernel file, which invalidates its cache (for a
developer's tree as for a user's checkout after a pull).
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PLANNER = "src/lat_planner/lat_planner"
CLOSED_LOOP = "src/lat_sim/lat_sim/closed_loop"
# Kernel file -> the files whose jitted functions (and globals) it compiles in.
CALLEES = {
    f"{PLANNER}/structured_qp_block.py": [f"{PLANNER}/structured_qp.py"],
    f"{CLOSED_LOOP}/pair_kernel.py": [f"{PLANNER}/structured_qp.py"],
    f"{CLOSED_LOOP}/block_kernel.py": [
        f"{PLANNER}/structured_qp.py",
        f"{PLANNER}/structured_qp_block.py",
        f"{CLOSED_LOOP}/pair_kernel.py",
    ],
}
KEY = re.compile(r"^# numba cache key: ([0-9a-f]{16})$", re.M)


def cache_key(callees: list[str]) -> str:
    digest = hashlib.sha256()
    for name in callees:
        digest.update((ROOT / name).read_bytes())
    return digest.hexdigest()[:16]


@pytest.mark.parametrize("kernel", sorted(CALLEES))
def test_each_kernel_names_the_sources_it_compiles_in(kernel: str) -> None:
    expected = cache_key(CALLEES[kernel])
    found = KEY.findall((ROOT / kernel).read_text())
    assert found == [expected], (
        f"{kernel}: a function it compiles in changed; replace its line "
        f"'# numba cache key: ...' by '# numba cache key: {expected}' (so its numba "
        f"cache is rebuilt)"
    )


def test_every_file_that_compiles_in_another_ones_kernels_is_listed() -> None:
    """A jitted module importing from another jitted module must be in CALLEES."""
    jitted = {
        str(p.relative_to(ROOT))
        for p in (ROOT / "src").rglob("*.py")
        if "/test/" not in str(p) and re.search(r"^@njit", p.read_text(), re.M)
    }
    for name in sorted(jitted):
        text = (ROOT / name).read_text()
        imports = set(re.findall(r"^from (lat_\w+(?:\.\w+)*) import", text, re.M))
        sources = {f"src/{m.split('.')[0]}/{m.replace('.', '/')}.py" for m in imports}
        jitted_imports = sorted(sources & jitted)
        if jitted_imports:
            assert set(jitted_imports) <= set(CALLEES.get(name, [])), (name, jitted_imports)
