"""otil.ot on numpy arrays: arrays in, arrays out, as POT's solvers (and agreeing with them)."""

import numpy as np
import ot as pot
import pytest
import torch

import otil.ot as ot


def test_sinkhorn_and_emd_on_arrays_return_arrays_equal_to_pots():
    rng = np.random.default_rng(0)
    C, a, b = rng.random((5, 7)), rng.random(5), rng.random(7)
    a, b = a / a.sum(), b / b.sum()
    P = ot.sinkhorn(C, a, b, eps=0.1, tol=1e-12, max_iter=100_000)
    assert isinstance(P, np.ndarray) and P.dtype == np.float64 and P.shape == (5, 7)
    np.testing.assert_allclose(P, pot.sinkhorn(a, b, C, 0.1, stopThr=1e-12, numItermax=100_000), atol=1e-10)
    E = ot.emd(C, a, b)
    assert isinstance(E, np.ndarray)
    np.testing.assert_allclose(E, pot.emd(a, b, C), atol=1e-12)


def test_info_mask_and_dtype_follow_the_inputs_and_tensors_stay_tensors():
    C = np.random.default_rng(1).random((2, 4, 4)).astype(np.float32)
    P, info = ot.sinkhorn(C, None, None, eps=0.2, return_info=True, mask=np.ones((4, 4), bool))
    assert P.dtype == np.float32 and P.shape == (2, 4, 4)
    assert isinstance(info.marginal_error, np.ndarray) and info.marginal_error.shape == (2,)
    assert isinstance(ot.sinkhorn(torch.from_numpy(C), None, None), torch.Tensor)
    assert isinstance(ot.dtw(C[0]), np.ndarray) and isinstance(ot.gw(C[0], C[1]), np.ndarray)


def test_bad_arrays_get_the_solvers_own_errors():
    with pytest.raises(ot.OTInputError, match="contains NaN or inf"):
        ot.sinkhorn(np.array([[0.0, np.nan], [1.0, 0.0]]))
