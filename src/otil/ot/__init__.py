"""Optimal-transport solvers on cost tensors: no RL, no environments.

Every solver takes costs (or intra-space costs, for the Gromov solvers) with
optional leading batch dims and optional weights, and returns an alignment
matrix of shape ``(..., n, m)``; ``return_info=True`` adds a
`SolverInfo` (iterations, marginal error, objective value). Tensors in, tensors out; numpy
arrays in, numpy arrays out, as POT's solvers do (``otil.ot.sinkhorn(C, a, b, eps=0.05)`` on arrays).
"""

from otil.ot import dtw as _dtw
from otil.ot import emd as _emd
from otil.ot import greedy as _greedy
from otil.ot import gromov as _gromov
from otil.ot import identity as _identity
from otil.ot import nearest as _nearest
from otil.ot import orca as _orca
from otil.ot import sinkhorn as _sinkhorn
from otil.ot import sinkhorn_log as _sinkhorn_log
from otil.ot import unbalanced as _unbalanced
from otil.ot._common import ConvergenceWarning, OTInputError, SolverInfo, numpy_io
from otil.ot.dtw import quadratic_tensor
from otil.ot.gromov import gw_energy
from otil.ot.masks import band_mask, band_masks
from otil.ot.orca import orca_log_coverage

dtw, gdtw, soft_dtw = numpy_io(_dtw.dtw), numpy_io(_dtw.gdtw), numpy_io(_dtw.soft_dtw)
emd, greedy, gw = numpy_io(_emd.emd), numpy_io(_greedy.greedy), numpy_io(_gromov.gw)
identity, nearest, orca = numpy_io(_identity.identity), numpy_io(_nearest.nearest), numpy_io(_orca.orca)
sinkhorn, sinkhorn_unbalanced = numpy_io(_sinkhorn.sinkhorn), numpy_io(_unbalanced.sinkhorn_unbalanced)
sinkhorn_log = numpy_io(_sinkhorn_log.sinkhorn_log)
sinkhorn_row_costs = numpy_io(_sinkhorn.sinkhorn_row_costs)

__all__ = [
    "ConvergenceWarning",
    "OTInputError",
    "SolverInfo",
    "band_mask",
    "band_masks",
    "dtw",
    "emd",
    "gdtw",
    "greedy",
    "gw",
    "gw_energy",
    "identity",
    "nearest",
    "orca",
    "orca_log_coverage",
    "quadratic_tensor",
    "sinkhorn",
    "sinkhorn_log",
    "sinkhorn_row_costs",
    "sinkhorn_unbalanced",
    "soft_dtw",
]
