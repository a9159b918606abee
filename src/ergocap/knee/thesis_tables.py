"""Numbers printed in thesis chapter 5, for side-by-side tables and for the checks of its arithmetic.

Table 10 (femur LOOCV MSE per left-out participant, classic PCA / minimisation) and
Table 11 (tibia, classic PCA) with their printed means, and Table 5 (mean misalignment:
quaternion scalar first, position in mm). :func:`recomputed_means` redoes the means from
the rows: two printed means disagree with their own rows (femur case 2 classic: printed
9.6, rows 28.85; case 1 minimisation: printed 380.26, rows 379.15), see ``docs/knee.md``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TABLE_10", "TABLE_10_PRINTED_MEAN", "TABLE_11", "TABLE_11_PRINTED_MEAN", "TABLE_5", "recomputed_means"]

#: Table 10: rows = left-out participant 1..9; columns (case, method).
TABLE_10 = {
    (1, "classic"): [7.78, 6.62, 16.61, 19.70, 12.21, 4.52, 1.05, 5.32, 0.93],
    (1, "min"): [39.55, 6.79, 433.12, 2888.30, 29.52, 6.90, 1.32, 6.37, 0.49],
    (2, "classic"): [26.92, 9.02, 62.89, 71.69, 50.49, 10.56, 0.02, 27.02, 1.07],
    (2, "min"): [15.4, 77.31, 100.45, 138.86, 29.86, 46.78, 0.47, 34.14, 0.53],
    (3, "classic"): [31.22, 119.37, 33.49, 48.06, 49.54, 50.89, 43.56, 273.45, 74.52],
    (3, "min"): [223.96, 254.43, 2377.39, 62.01, 244.22, 140.08, 44.89, 178.75, 71.87],
}
TABLE_10_PRINTED_MEAN = {(1, "classic"): 8.3, (1, "min"): 380.26, (2, "classic"): 9.6, (2, "min"): 49.31,
                         (3, "classic"): 80.46, (3, "min"): 399.73}

#: Table 11: tibia cases 1-4, classic PCA.
TABLE_11 = {
    1: [22.64, 51.85, 52.37, 108.44, 98.06, 16.32, 3.77, 78.62, 3.60],
    2: [25.21, 39.36, 43.21, 76.64, 75.57, 10.53, 3.31, 58.87, 2.96],
    3: [18.87, 20.43, 19.68, 58.28, 21.79, 7.90, 1.54, 34.21, 0.71],
    4: [21.06, 24.6, 26.42, 60.41, 70.24, 11.31, 1.30, 47.76, 0.88],
}
TABLE_11_PRINTED_MEAN = {1: 48.41, 2: 37.29, 3: 20.39, 4: 29.33}

#: Table 5: mean misalignments over the thesis's seven legs (printed with w < 0).
TABLE_5 = {"femur": {"q": (-0.9989, 0.0223, -0.0344, 0.0218), "p_mm": (-6.4331, -3.2410, 0.5945)},
           "tibia": {"q": (-0.9613, 0.0215, -0.2729, 0.0324), "p_mm": (1.5436, -5.3269, 0.4470)}}


def recomputed_means() -> dict[str, dict]:
    """The means of Tables 10 and 11 redone from their rows, next to the printed ones."""
    out: dict[str, dict] = {"table_10": {}, "table_11": {}}
    for k, rows in TABLE_10.items():
        out["table_10"][k] = (float(np.mean(rows)), TABLE_10_PRINTED_MEAN[k])
    for k, rows in TABLE_11.items():
        out["table_11"][k] = (float(np.mean(rows)), TABLE_11_PRINTED_MEAN[k])
    return out
