"""The paper's DCFP sets A-J (Table 1) and its tuned CFP (Table 2).

Table 1 gives w_d x 1e1, w_theta x 1e4, w_kappa x 1e6, w_kappa_dot x 1e5,
w_kappa_ddot x 1e4; the values here are in plain units.
"""

from __future__ import annotations

from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters

# Column scales of Tables 1 and 2.
_SCALE = (1e1, 1e4, 1e6, 1e5, 1e4)

_TABLE_1 = {
    "A": (1.49, 3.38, 1.61, 2.34, 0.846),
    "B": (0.811, 0.284, 2.33, 2.36, 3.91),
    "C": (0.557, 3.56, 2.13, 0.803, 0.908),
    "D": (0.875, 0.563, 0.906, 1.48, 1.23),
    "E": (2.87, 0.356, 0.475, 1.23, 1.94),
    "F": (2.84, 0.388, 0.253, 6.19, 7.98),
    "G": (0.738, 0.956, 0.233, 5.55, 1.12),
    "H": (7.74, 2.08, 2.86, 5.33, 2.88),
    "I": (1.55, 0.514, 2.10, 1.20, 1.20),
    "J": (2.37, 0.358, 1.95, 0.548, 8.46),
}

_TABLE_2 = {
    "A": (1.96, 0.442, 2.58e-06, 6.33, 0.143, 1.00),
    "B": (0.821, 0.150, 0.278, 6.16, 1.47, 1.00),
    "C": (1.29, 0.813, 7.61e-06, 6.28, 0.0637, 0.992),
    "D": (1.78, 0.196, 0.202, 6.02, 0.742, 0.997),
    "E": (3.53, 2.87e-05, 0.126, 4.56, 1.34, 0.976),
    "F": (1.96, 2.91e-04, 0.228, 4.28, 3.07, 0.974),
    "G": (1.34, 0.129, 0.248, 6.76, 0.327, 0.998),
    "H": (2.92, 0.156, 1.84e-10, 5.48, 0.841, 0.997),
    "I": (1.89, 1.58e-07, 0.434, 6.22, 0.230, 1.00),
    "J": (1.58, 0.0152, 0.196, 3.74, 4.18, 1.00),
}

# Table 3: test cost with the DCFP planner and with the tuned planner.
PAPER_TEST_COSTS = {
    "A": (7135.3, 6480.6),
    "B": (5621.0, 5386.5),
    "C": (6923.8, 5863.5),
    "D": (3047.7, 2968.7),
    "E": (3040.3, 3066.5),
    "F": (6810.1, 6870.7),
    "G": (4622.1, 4688.5),
    "H": (11622.0, 11589.0),
    "I": (4530.8, 4266.6),
    "J": (6249.8, 5806.9),
}

# Table 3's relative change column as printed (percent).
PAPER_RELATIVE_CHANGES_PERCENT = {
    "A": -9.18,
    "B": -4.17,
    "C": -15.32,
    "D": -2.59,
    "E": 0.86,
    "F": 0.89,
    "G": 1.44,
    "H": -0.28,
    "I": -5.83,
    "J": -7.09,
}

SET_NAMES = tuple(_TABLE_1)


def paper_dcfp(name: str) -> DesiredCostFunctionParameters:
    """DCFP set ``name`` (A-J) of the paper's Table 1."""
    key = name.strip().upper()
    if key not in _TABLE_1:
        raise KeyError(f"unknown DCFP set {name!r}; the paper's sets are {', '.join(SET_NAMES)}")
    return DesiredCostFunctionParameters(
        *(v * s for v, s in zip(_TABLE_1[key], _SCALE, strict=True))
    )


def paper_tuned_cfp(name: str) -> CostFunctionParameters:
    """The paper's tuned CFP for set ``name`` (Table 2)."""
    key = name.strip().upper()
    if key not in _TABLE_2:
        raise KeyError(f"unknown DCFP set {name!r}; the paper's sets are {', '.join(SET_NAMES)}")
    *weights, decay = _TABLE_2[key]
    return CostFunctionParameters.from_weights(
        [v * s for v, s in zip(weights, _SCALE, strict=True)], decay=decay
    )
