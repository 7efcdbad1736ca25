"""Prepared sections: the exchangeable ``.npz`` of design section 3.

One file per continuous section of M rows (k = 0..M-1) and horizon N:

==========  ============  =====================================================
array       shape         meaning
==========  ============  =====================================================
t           (M,)          time of each row, s (bag time), spaced by ts
v_plan      (M, N)        planned speeds of horizon steps k..k+N-1, m/s, > 0
ref_plan    (M, N+1, 3)   estimated [theta_ref, kappa_ref, kappa_dot_ref] at
                          the planned positions, tau = 0..N
delta_d     (M,)          reference switch offset (eq. 8-9), m
v_sim       (M,)          speed of the simulation step k -> k+1, m/s, > 0
ref_true    (M, 3)        true [theta, kappa, kappa_dot] at the vehicle
x0          (4,)          initial simulated state [d, theta, kappa, kappa_dot]
ts          ()            sample time, s, > 0
u_min       ()            lower bound of kappa_ddot, 1/(m s^2) (may be -inf)
u_max       ()            upper bound of kappa_ddot, 1/(m s^2) (may be +inf)
==========  ============  =====================================================

Optional, all or none (:class:`SectionGeometry`; ``prepare`` writes them, a ROS
replay needs them to publish what a vehicle would):

============  ==========  ===================================================
row_stamps    (M,)        stamp of each row, ns (integer; ``t`` in float s rounds)
centre_pose   (M, 3)      true-centreline point at the vehicle: x, y in frame
                          ``odom`` (m) and its heading (rad)
lane_points   (P, 3)      the lane estimates the rows use, concatenated: x, y
                          (m, ``odom``), heading (rad) of each point
lane_offsets  (L+1,)      estimate j is ``lane_points[lane_offsets[j]:lane_offsets[j+1]]``
lane_stamps   (L,)        stamp of each estimate, ns (integer)
lane_of_row   (M,)        the estimate row k plans with (integer)
v_plan_last   (M,)        planned speed at tau = N (the longitudinal plan's last point), m/s
============  ==========  ===================================================

Optional on its own (``prepare`` writes it; older files and synthetic sections lack it):

=================  ==========  ================================================
horizon_outside_m  (M, N+1)    how far each planned position (the tau of
                               ``ref_plan``) lies beyond the lane estimate's last
                               point read (> 0: the reference there is the
                               reader's continuation, beyond the estimate's view)
                               or before its first (< 0), m; 0 among its points
=================  ==========  ================================================
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lat_sim.errors import SectionFormatError
from lat_sim.output_files import atomic_write

ARRAY_NAMES = (
    "t",
    "v_plan",
    "ref_plan",
    "delta_d",
    "v_sim",
    "ref_true",
    "x0",
    "ts",
    "u_min",
    "u_max",
)


GEOMETRY_NAMES = (
    "row_stamps",
    "centre_pose",
    "lane_points",
    "lane_offsets",
    "lane_stamps",
    "lane_of_row",
    "v_plan_last",
)
_INTEGER_GEOMETRY = ("row_stamps", "lane_offsets", "lane_stamps", "lane_of_row")
# Optional arrays of their own (module docstring), each with its shape in (M, N).
VIEW_NAMES = ("horizon_outside_m",)


@dataclass(frozen=True)
class SectionGeometry:
    """A section's drive as geometry in ``odom`` (module docstring): what the ROS sim
    publishes as odometry, lane models and longitudinal plans."""

    row_stamps: NDArray[np.int64]
    centre_pose: NDArray[np.float64]
    lane_points: NDArray[np.float64]
    lane_offsets: NDArray[np.int64]
    lane_stamps: NDArray[np.int64]
    lane_of_row: NDArray[np.int64]
    v_plan_last: NDArray[np.float64]

    def lane(self, j: int) -> NDArray[np.float64]:
        """Points (P_j, 3) of lane estimate j: x, y, heading."""
        return self.lane_points[self.lane_offsets[j] : self.lane_offsets[j + 1]]

    def arrays(self) -> dict[str, NDArray[np.float64] | NDArray[np.int64]]:
        return {n: getattr(self, n) for n in GEOMETRY_NAMES}


def validate_geometry(arrays: dict[str, np.ndarray], m: int, where: str) -> SectionGeometry:
    """Check the optional geometry arrays of a section of M rows; return them typed."""

    def fail(name: str, problem: str) -> SectionFormatError:
        return SectionFormatError(f"{where}: array '{name}' {problem}")

    missing = [n for n in GEOMETRY_NAMES if n not in arrays]
    if missing:
        raise fail(missing[0], "is missing (the geometry arrays come all together or not at all)")
    typed: dict[str, np.ndarray] = {}
    for name in GEOMETRY_NAMES:
        value = np.asarray(arrays[name])
        if name in _INTEGER_GEOMETRY:
            if not np.issubdtype(value.dtype, np.integer):
                raise fail(name, f"must be integers, has dtype {value.dtype}")
            typed[name] = value.astype(np.int64)
        else:
            if not np.issubdtype(value.dtype, np.floating) or not np.all(np.isfinite(value)):
                raise fail(name, "must be finite real numbers")
            typed[name] = value.astype(np.float64)
    offsets = typed["lane_offsets"]
    lanes = offsets.shape[0] - 1
    expected = {
        "row_stamps": (m,),
        "centre_pose": (m, 3),
        "lane_points": (int(offsets[-1]) if offsets.size else -1, 3),
        "lane_stamps": (lanes,),
        "lane_of_row": (m,),
        "v_plan_last": (m,),
    }
    if offsets.ndim != 1 or lanes < 1 or offsets[0] != 0 or np.any(np.diff(offsets) < 2):
        raise fail("lane_offsets", "must start at 0 and grow by >= 2 points per lane estimate")
    for name, shape in expected.items():
        if typed[name].shape != shape:
            raise fail(name, f"must have shape {shape}, has {typed[name].shape}")
    rows = typed["lane_of_row"]
    if np.any((rows < 0) | (rows >= lanes)):
        raise fail("lane_of_row", f"must index the {lanes} lane estimates")
    if np.any(typed["v_plan_last"] <= 0.0):
        raise fail("v_plan_last", "must be > 0 (speed, m/s)")
    return SectionGeometry(**typed)


@dataclass(frozen=True)
class PreparedSection:
    """One continuous section, validated (see the module docstring for the arrays)."""

    name: str
    t: NDArray[np.float64]
    v_plan: NDArray[np.float64]
    ref_plan: NDArray[np.float64]
    delta_d: NDArray[np.float64]
    v_sim: NDArray[np.float64]
    ref_true: NDArray[np.float64]
    x0: NDArray[np.float64]
    ts: float
    u_min: float
    u_max: float
    source: str = field(default="", compare=False)
    geometry: SectionGeometry | None = field(default=None, compare=False)
    horizon_outside_m: NDArray[np.float64] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        where = self.source or self.name
        validate_arrays({n: getattr(self, n) for n in ARRAY_NAMES}, where)
        if self.geometry is not None:
            validate_geometry(self.geometry.arrays(), self.steps, where)
        if self.horizon_outside_m is not None:
            validate_horizon_outside(self.horizon_outside_m, self.v_plan.shape, where)

    @property
    def steps(self) -> int:
        """M, the number of rows."""
        return int(self.t.shape[0])

    @property
    def horizon_steps(self) -> int:
        """N, the planning horizon."""
        return int(self.v_plan.shape[1])

    def first_rows(self, rows: int) -> PreparedSection:
        """The section cut to its first ``rows`` rows (at least 2), geometry included."""
        rows = max(2, min(self.steps, int(rows)))
        cut = {n: getattr(self, n)[:rows] for n in ("t", "v_plan", "ref_plan", "delta_d")}
        cut.update({n: getattr(self, n)[:rows] for n in ("v_sim", "ref_true")})
        geometry = self.geometry
        if geometry is not None:
            geometry = replace(
                geometry,
                row_stamps=geometry.row_stamps[:rows],
                centre_pose=geometry.centre_pose[:rows],
                lane_of_row=geometry.lane_of_row[:rows],
                v_plan_last=geometry.v_plan_last[:rows],
            )
        outside = self.horizon_outside_m
        outside = None if outside is None else outside[:rows]
        return replace(self, **cut, geometry=geometry, horizon_outside_m=outside)

    def rows(self, start: int, stop: int) -> PreparedSection:
        """Rows ``start:stop`` (at least 2) as a section of their own: it starts, as every
        prepared section does, on the true centreline, ``x0 = [0, ref_true[start]]``."""
        if not 0 <= start < stop - 1 < self.steps:
            raise SectionFormatError(
                f"section {self.name!r}: rows {start}:{stop} are not 2 or more of its {self.steps}"
            )
        cut = {n: getattr(self, n)[start:stop] for n in ("t", "v_plan", "ref_plan", "delta_d")}
        cut.update({n: getattr(self, n)[start:stop] for n in ("v_sim", "ref_true")})
        geometry = self.geometry
        if geometry is not None:
            used, lane_of_row = np.unique(geometry.lane_of_row[start:stop], return_inverse=True)
            lanes = [geometry.lane(int(j)) for j in used]
            geometry = replace(
                geometry,
                row_stamps=geometry.row_stamps[start:stop],
                centre_pose=geometry.centre_pose[start:stop],
                lane_points=np.concatenate(lanes),
                lane_offsets=np.concatenate(([0], np.cumsum([len(x) for x in lanes]))),
                lane_stamps=geometry.lane_stamps[used],
                lane_of_row=lane_of_row.astype(np.int64),
                v_plan_last=geometry.v_plan_last[start:stop],
            )
        x0 = np.array([0.0, *self.ref_true[start]])
        outside = self.horizon_outside_m
        outside = None if outside is None else outside[start:stop]
        return replace(self, **cut, x0=x0, geometry=geometry, horizon_outside_m=outside)

    def with_horizon(self, horizon_steps: int) -> PreparedSection:
        """The section planned over its first ``horizon_steps`` steps only: the same rows,
        each horizon's first N speeds and N + 1 reference points (N <= its own)."""
        n = int(horizon_steps)
        if not 1 <= n <= self.horizon_steps:
            raise SectionFormatError(
                f"section {self.name!r}: horizon {n} is not in 1..{self.horizon_steps}"
            )
        if n == self.horizon_steps:
            return self
        geometry = self.geometry
        if geometry is not None:  # the speed at the last reference point, v_plan[k, N]
            geometry = replace(geometry, v_plan_last=self.v_plan[:, n].copy())
        outside = self.horizon_outside_m
        return replace(
            self,
            v_plan=self.v_plan[:, :n].copy(),
            ref_plan=self.ref_plan[:, : n + 1].copy(),
            geometry=geometry,
            horizon_outside_m=None if outside is None else outside[:, : n + 1].copy(),
        )

    def renamed(self, name: str) -> PreparedSection:
        return replace(self, name=name)

    def desired_states(self) -> NDArray[np.float64]:
        """x_des_k = [0, theta, kappa, kappa_dot] of the true centreline, (M, 4)."""
        desired = np.zeros((self.steps, 4))
        desired[:, 1:] = self.ref_true
        return desired

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of the ``.npz`` (the geometry's and ``horizon_outside_m`` too, if the
        section has them)."""
        out: dict[str, np.ndarray] = {
            n: np.asarray(getattr(self, n), dtype=np.float64) for n in ARRAY_NAMES
        }
        if self.geometry is not None:
            out.update(self.geometry.arrays())
        if self.horizon_outside_m is not None:
            out["horizon_outside_m"] = np.asarray(self.horizon_outside_m, dtype=np.float64)
        return out


def validate_horizon_outside(
    value: np.ndarray, v_plan_shape: tuple[int, ...], where: str
) -> NDArray[np.float64]:
    """Check the optional ``horizon_outside_m`` of a section whose ``v_plan`` is (M, N)."""
    array = np.asarray(value)
    m, n = v_plan_shape
    if array.shape != (m, n + 1):
        raise SectionFormatError(
            f"{where}: array 'horizon_outside_m' must have shape {(m, n + 1)}, has {array.shape}"
        )
    if not np.issubdtype(array.dtype, np.floating) or not np.all(np.isfinite(array)):
        raise SectionFormatError(f"{where}: array 'horizon_outside_m' must be finite real numbers")
    return array.astype(np.float64)


def _first_bad_index(mask: NDArray[np.bool_]) -> str:
    index = tuple(int(i) for i in np.argwhere(mask)[0])
    return str(index[0]) if len(index) == 1 else str(index)


def validate_arrays(arrays: dict[str, NDArray[np.float64]], where: str) -> None:
    """Check shapes, finiteness and ranges; the error names file, array and first bad index."""

    def fail(name: str, problem: str) -> SectionFormatError:
        return SectionFormatError(f"{where}: array '{name}' {problem}")

    for name in ARRAY_NAMES:
        if name not in arrays:
            raise fail(name, "is missing")
    shapes = {n: np.shape(arrays[n]) for n in ARRAY_NAMES}
    if len(shapes["t"]) != 1:
        raise fail("t", f"must have shape (M,), has {shapes['t']}")
    m = shapes["t"][0]
    if m < 2:
        raise fail("t", f"must have at least 2 rows (one simulation step), has {m}")
    if len(shapes["v_plan"]) != 2 or shapes["v_plan"][0] != m or shapes["v_plan"][1] < 1:
        raise fail("v_plan", f"must have shape (M={m}, N) with N >= 1, has {shapes['v_plan']}")
    n = shapes["v_plan"][1]
    expected = {
        "ref_plan": (m, n + 1, 3),
        "delta_d": (m,),
        "v_sim": (m,),
        "ref_true": (m, 3),
        "x0": (4,),
        "ts": (),
        "u_min": (),
        "u_max": (),
    }
    for name, shape in expected.items():
        if shapes[name] != shape:
            raise fail(name, f"must have shape {shape} (M={m}, N={n}), has {shapes[name]}")
    for name in ARRAY_NAMES:
        value = np.asarray(arrays[name])
        if not np.issubdtype(value.dtype, np.number) or np.iscomplexobj(value):
            raise fail(name, f"must be real numbers, has dtype {value.dtype}")
        if name in ("u_min", "u_max"):
            bad = np.isnan(value)
            what = "is NaN"
        else:
            bad = ~np.isfinite(value)
            what = "is not finite (NaN or inf)"
        if np.any(bad):
            index = "" if value.ndim == 0 else f" at index {_first_bad_index(np.atleast_1d(bad))}"
            raise fail(name, f"{what}{index}")
    for name in ("v_plan", "v_sim"):
        bad = np.asarray(arrays[name]) <= 0.0
        if np.any(bad):
            index = _first_bad_index(bad)
            value = np.asarray(arrays[name])[tuple(int(i) for i in np.argwhere(bad)[0])]
            raise fail(name, f"must be > 0 (speed, m/s), is {float(value)!r} at index {index}")
    if not float(arrays["ts"]) > 0.0:
        raise fail("ts", f"must be > 0 (sample time, s), is {float(arrays['ts'])!r}")
    if not float(arrays["u_min"]) < float(arrays["u_max"]):
        raise SectionFormatError(
            f"{where}: arrays 'u_min' < 'u_max' required, have "
            f"u_min={float(arrays['u_min'])!r}, u_max={float(arrays['u_max'])!r}"
        )
    steps = np.diff(np.asarray(arrays["t"], dtype=np.float64))
    if np.any(steps <= 0.0):
        raise fail(
            "t", f"must be strictly increasing, is not at index {int(np.argmax(steps <= 0.0)) + 1}"
        )
    ts = float(arrays["ts"])
    # Rows are resampled to Ts; a spacing that disagrees means ts is wrong.
    off = np.abs(steps - ts) > 1e-4 * ts
    if np.any(off):
        i = int(np.argmax(off))
        raise fail(
            "t", f"must be spaced by ts={ts!r} s, steps by {float(steps[i])!r} s at index {i + 1}"
        )


def load_section(path: str | Path) -> PreparedSection:
    """Read and validate one prepared-section ``.npz``."""
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise SectionFormatError(f"{path}: not an .npz archive (a single .npy array?)")
        with data:
            names = (*ARRAY_NAMES, *GEOMETRY_NAMES, *VIEW_NAMES)
            arrays = {name: np.asarray(data[name]) for name in names if name in data.files}
    except FileNotFoundError as err:
        raise SectionFormatError(f"{path}: no such file") from err
    except SectionFormatError:
        raise
    # MemoryError: a header that claims an array larger than memory (a damaged file).
    except (OSError, ValueError, TypeError, zipfile.BadZipFile, EOFError, MemoryError) as err:
        raise SectionFormatError(f"{path}: not a readable .npz file ({err})") from err
    validate_arrays(arrays, str(path))
    m = int(np.shape(arrays["t"])[0])
    has_geometry = any(n in arrays for n in GEOMETRY_NAMES)
    geometry = validate_geometry(arrays, m, str(path)) if has_geometry else None
    outside = arrays.get("horizon_outside_m")
    if outside is not None:
        outside = validate_horizon_outside(outside, np.shape(arrays["v_plan"]), str(path))
    return PreparedSection(
        name=path.stem,
        source=str(path),
        **{n: np.asarray(arrays[n], dtype=np.float64) for n in ARRAY_NAMES[:7]},
        ts=float(arrays["ts"]),
        u_min=float(arrays["u_min"]),
        u_max=float(arrays["u_max"]),
        geometry=geometry,
        horizon_outside_m=outside,
    )


def save_section(section: PreparedSection, path: str | Path) -> Path:
    """Write ``section`` as an uncompressed ``.npz`` with the arrays of design section 3.

    The file is written whole or not at all (a temporary file renamed over ``path``; a
    link at ``path`` is replaced, not written through): a failure or an interrupt never
    leaves a partial section. Raises OutputFolderError (an OSError) if it cannot be written.
    """
    arrays = section.arrays()
    # allow_pickle: numpy's default, named so that mypy does not match an array to it.
    return atomic_write(path, lambda stream: np.savez(stream, allow_pickle=True, **arrays))


def section_paths(path: str | Path) -> list[Path]:
    """The ``.npz`` files of ``path``: the file itself, or a directory's, sorted by name."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.npz"))
        if not files:
            raise SectionFormatError(f"{path}: directory holds no .npz prepared sections")
        return files
    if not path.exists():
        raise SectionFormatError(f"{path}: no such file or directory")
    return [path]


def load_sections(paths: str | Path | Iterable[str | Path]) -> list[PreparedSection]:
    """Load every section under one or more files or directories."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    return [load_section(p) for given in paths for p in section_paths(given)]


def check_one_planner(sections: Sequence[PreparedSection], planner_settings: bool = True) -> None:
    """Refuse sections that one planner cannot run: a different horizon N, and with
    ``planner_settings`` (one parameter file or planner node serves all sections: tune,
    experiment, replay) a different sample time Ts or input bounds (u_min, u_max).

    Raises:
        SectionFormatError: one line naming the first two sections that differ, and how.
    """
    if not sections:
        return
    first = sections[0]
    keys: list[tuple[str, str]] = [("horizon_steps", "horizon N")]
    if planner_settings:
        keys += [("ts", "sample time Ts"), ("u_min", "bound u_min"), ("u_max", "bound u_max")]
    for other in sections[1:]:
        for key, label in keys:
            mine, theirs = getattr(first, key), getattr(other, key)
            if mine != theirs:
                # by file where they came from one (two folders may hold the same names)
                one, two = (s.source or s.name for s in (first, other))
                raise SectionFormatError(
                    f"sections {one} and {two} differ in their {label} "
                    f"({mine:g} and {theirs:g}): one planner runs all sections, prepare "
                    "them alike (the same --horizon, --ts, --u-min, --u-max) or pass them "
                    "separately"
                )
