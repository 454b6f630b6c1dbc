"""`StackedRows`: a Jacobian kept as its families' row blocks gives SLSQP the same rows as the stacked matrix."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from trajplan.method.local import StackedRows, dense_rows


def test_the_picked_rows_are_those_of_the_stacked_matrix_with_narrow_blocks_padded_by_zeros() -> None:
    rng = np.random.default_rng(0)
    dense = rng.normal(size=(4, 5))  # as wide as x
    narrow = sp.random(6, 3, density=0.5, random_state=1, format="csr")  # the first 3 variables only
    empty = np.zeros((0, 5))
    stacked = np.vstack([dense, np.hstack([narrow.toarray(), np.zeros((6, 2))]), empty])
    jacobian = StackedRows([dense, narrow, empty], 5)
    assert jacobian.shape == stacked.shape
    np.testing.assert_array_equal(jacobian.toarray(), stacked)
    for selected in (np.array([0, 3, 4, 9]), np.array([5]), np.array([], int), np.arange(10)):
        np.testing.assert_array_equal(dense_rows(jacobian, selected), stacked[selected])
        np.testing.assert_array_equal(dense_rows(sp.csr_matrix(stacked), selected), stacked[selected])
        np.testing.assert_array_equal(dense_rows(stacked, selected), stacked[selected])
