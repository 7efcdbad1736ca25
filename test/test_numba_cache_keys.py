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
KEY = re.compile(r"^# numba cache key: ([0-9a-f]{16})$", re.M)


def _jitted_sources() -> set[str]:
    """Every source file (tests excluded) that defines a numba kernel."""
    return {
        str(p.relative_to(ROOT))
        for p in (ROOT / "src").rglob("*.py")
        if "/test/" not in str(p) and re.search(r"^@njit", p.read_text(), re.M)
    }


def _direct_imports(name: str) -> set[str]:
    """The workspace files that ``name`` imports from (``from lat_x.y import ...``)."""
    text = (ROOT / name).read_text()
    modules = set(re.findall(r"^from (lat_\w+(?:\.\w+)*) import", text, re.M))
    sources = {f"src/{m.split('.')[0]}/{m.replace('.', '/')}.py" for m in modules}
    return {s for s in sources if (ROOT / s).is_file()}


def callees_from_imports() -> dict[str, list[str]]:
    """Kernel file -> the files it compiles in: the jitted files it imports, followed
    through their own imports, and every workspace file any of them imports a name from
    (numba freezes imported globals, such as the CFP column indices of
    lat_planner.weights, into the compiled code). Derived from the sources, so a new
    kernel or a new import is covered at once."""
    jitted = _jitted_sources()
    callees: dict[str, list[str]] = {}
    for name in sorted(jitted):
        seen: set[str] = set()
        todo = sorted(_direct_imports(name))
        while todo:
            callee = todo.pop()
            if callee not in seen and callee != name:
                seen.add(callee)
                if callee in jitted:
                    todo.extend(sorted(_direct_imports(callee)))
        if seen:
            callees[name] = sorted(seen)
    return callees


CALLEES = callees_from_imports()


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


def test_the_derived_callees_hold_the_known_kernels() -> None:
    """The derivation finds the kernels we know of (so a broken regex cannot pass)."""
    closed_loop = "src/lat_sim/lat_sim/closed_loop"
    planner = "src/lat_planner/lat_planner"
    assert f"{planner}/structured_qp.py" in CALLEES[f"{closed_loop}/block_kernel.py"]
    assert f"{closed_loop}/pair_kernel.py" in CALLEES[f"{closed_loop}/block_kernel.py"]
    assert f"{planner}/structured_qp.py" in CALLEES[f"{closed_loop}/pair_kernel.py"]
    assert f"{planner}/vehicle_model.py" in CALLEES[f"{closed_loop}/pair_kernel.py"]
    assert CALLEES[f"{planner}/structured_qp.py"] == [f"{planner}/vehicle_model.py"]
    # An imported global (the CFP columns) is compiled in as well.
    assert f"{planner}/weights.py" in CALLEES[f"{closed_loop}/structured_qp_block.py"]
