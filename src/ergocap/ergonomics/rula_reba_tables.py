"""RULA and REBA score tables (1-based scores stored 0-based), as numpy arrays.

Copied from ``shared/reference/rula_reba_tables.json``, which the reference cross-checks
(``ergonomics_tables.md`` §2-3, confidence [A]): RULA against inria-larsen/ergo_prediction
(all of A and C; one cell of its Table B is wrong) and worksheet OCR; REBA against
rs9000/ergonomics (A, B, C identical) and worksheet OCR. ``tests/test_rula_reba.py`` checks
these arrays against the markdown tables and pins the cells the public copies get wrong.
"""

import numpy as np

__all__ = ["RULA_A", "RULA_B", "RULA_C", "REBA_A", "REBA_B", "REBA_C", "SOURCE"]

SOURCE = ("McAtamney & Corlett 1993, Applied Ergonomics 24:91-99 (RULA); Hignett & McAtamney 2000, Applied Ergonomics "
          "31:201-205 (REBA); tables cross-checked against the published worksheets and two public implementations")

#: [upper arm 1-6][lower arm 1-3][wrist 1-4][twist 1-2]
RULA_A = np.array([[[[1, 2], [2, 2], [2, 3], [3, 3]], [[2, 2], [2, 2], [3, 3], [3, 3]], [[2, 3], [3, 3], [3, 3], [4, 4]]], [[[2, 3], [3, 3], [3, 4], [4, 4]], [[3, 3], [3, 3], [3, 4], [4, 4]], [[3, 4], [4, 4], [4, 4], [5, 5]]], [[[3, 3], [4, 4], [4, 4], [5, 5]], [[3, 4], [4, 4], [4, 4], [5, 5]], [[4, 4], [4, 4], [4, 5], [5, 5]]], [[[4, 4], [4, 4], [4, 5], [5, 5]], [[4, 4], [4, 4], [4, 5], [5, 5]], [[4, 4], [4, 5], [5, 5], [6, 6]]], [[[5, 5], [5, 5], [5, 6], [6, 7]], [[5, 6], [6, 6], [6, 7], [7, 7]], [[6, 6], [6, 7], [7, 7], [7, 8]]], [[[7, 7], [7, 7], [7, 8], [8, 9]], [[8, 8], [8, 8], [8, 9], [9, 9]], [[9, 9], [9, 9], [9, 9], [9, 9]]]], dtype=np.int8)

#: [neck 1-6][trunk 1-6][legs 1-2]
RULA_B = np.array([[[1, 3], [2, 3], [3, 4], [5, 5], [6, 6], [7, 7]], [[2, 3], [2, 3], [4, 5], [5, 5], [6, 7], [7, 7]], [[3, 3], [3, 4], [4, 5], [5, 6], [6, 7], [7, 7]], [[5, 5], [5, 6], [6, 7], [7, 7], [7, 7], [8, 8]], [[7, 7], [7, 7], [7, 8], [8, 8], [8, 8], [8, 8]], [[8, 8], [8, 8], [8, 8], [8, 9], [9, 9], [9, 9]]], dtype=np.int8)

#: [wrist&arm 1-8][neck,trunk&leg 1-7]
RULA_C = np.array([[1, 2, 3, 3, 4, 5, 5], [2, 2, 3, 4, 4, 5, 5], [3, 3, 3, 4, 4, 5, 6], [3, 3, 3, 4, 5, 6, 6], [4, 4, 4, 5, 6, 7, 7], [4, 4, 5, 6, 6, 7, 7], [5, 5, 6, 6, 7, 7, 7], [5, 5, 6, 7, 7, 7, 7]], dtype=np.int8)

#: [neck 1-3][trunk 1-5][legs 1-4]
REBA_A = np.array([[[1, 2, 3, 4], [2, 3, 4, 5], [2, 4, 5, 6], [3, 5, 6, 7], [4, 6, 7, 8]], [[1, 2, 3, 4], [3, 4, 5, 6], [4, 5, 6, 7], [5, 6, 7, 8], [6, 7, 8, 9]], [[3, 3, 5, 6], [4, 5, 6, 7], [5, 6, 7, 8], [6, 7, 8, 9], [7, 8, 9, 9]]], dtype=np.int8)

#: [upper arm 1-6][lower arm 1-2][wrist 1-3]
REBA_B = np.array([[[1, 2, 2], [1, 2, 3]], [[1, 2, 3], [2, 3, 4]], [[3, 4, 5], [4, 5, 5]], [[4, 5, 5], [5, 6, 7]], [[6, 7, 8], [7, 8, 8]], [[7, 8, 8], [8, 9, 9]]], dtype=np.int8)

#: [score A 1-12][score B 1-12]
REBA_C = np.array([[1, 1, 1, 2, 3, 3, 4, 5, 6, 7, 7, 7], [1, 2, 2, 3, 4, 4, 5, 6, 6, 7, 7, 8], [2, 3, 3, 3, 4, 5, 6, 7, 7, 8, 8, 8], [3, 4, 4, 4, 5, 6, 7, 8, 8, 9, 9, 9], [4, 4, 4, 5, 6, 7, 8, 8, 9, 9, 9, 9], [6, 6, 6, 7, 8, 8, 9, 9, 10, 10, 10, 10], [7, 7, 7, 8, 9, 9, 9, 10, 10, 11, 11, 11], [8, 8, 8, 9, 10, 10, 10, 10, 10, 11, 11, 11], [9, 9, 9, 10, 10, 10, 11, 11, 11, 12, 12, 12], [10, 10, 10, 11, 11, 11, 11, 12, 12, 12, 12, 12], [11, 11, 11, 11, 12, 12, 12, 12, 12, 12, 12, 12], [12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12]], dtype=np.int8)
