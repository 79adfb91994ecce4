"""The settle's sparse factorisations without the transposition and, inside Newton, without
the pivot count it does not use (issue 25 item 4): the matrices SuperLU factors are the
same, entry for entry, so the settled state is the same bit for bit."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from granchain import sweep
from granchain.models import settle
from tests.scenes import make_scene


def test_every_matrix_the_settle_factors_is_its_transposition_bit_for_bit(monkeypatch):
    """issue 25 item 4: for every matrix a settle of the paper's curved scene factors (the
    damped Hessians of Newton and the final Hessian), the CSC handed to SuperLU without a
    transposition has the very arrays ``tocsc()`` gives (the coloured Hessian is exactly
    symmetric), and the settle still counts no negative mode at its minimum."""
    seen = []
    real = settle._as_csc

    def checked(h):
        c, t = real(h), h.tocsc()
        seen.append(all(np.array_equal(getattr(c, k), getattr(t, k))
                        for k in ("indptr", "indices", "data")))
        return c

    monkeypatch.setattr(settle, "_as_csc", checked)
    settle.settle_cache_clear()
    result = sweep.execute(make_scene({"solver.t_end": "3 ms"}, mass=14.1e-3, offset=40.5e-3))
    assert result.status == "ok", result.error
    assert len(seen) > 10 and all(seen)
    assert result.meta["settle_negative_modes"] == 0


def test_a_matrix_not_in_canonical_csr_is_transposed():
    """issue 25 item 4: unsorted column indices (not canonical) or a non-CSR matrix: the
    transposition, so an asymmetric or unsorted input is never misread."""
    h = sp.csr_matrix((np.array([2.0, 1.0, 3.0]), np.array([1, 0, 1]), np.array([0, 2, 3])),
                      shape=(2, 2))  # row 0's indices unsorted: [[1, 2], [0, 3]]
    assert not h.has_canonical_format
    c = settle._as_csc(h)
    assert np.array_equal(c.toarray(), [[1.0, 2.0], [0.0, 3.0]])
    coo = sp.coo_matrix(np.array([[1.0, 2.0], [0.0, 3.0]]))
    assert np.array_equal(settle._as_csc(coo).toarray(), coo.toarray())
