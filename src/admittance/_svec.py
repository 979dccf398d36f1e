"""The ``svec`` order of symmetric matrices, shared by the conic interface and the dense interior-point method.

Clarabel's ``PSDTriangleConeT`` stores a symmetric ``k x k`` matrix as its upper triangle by columns,
the off-diagonal entries scaled by ``sqrt(2)`` (so that the inner products of matrices and of their
vectors agree). :mod:`admittance._conic` and :mod:`admittance._ipm_cones` both use this index.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

__all__ = ["svec_index"]


@functools.lru_cache(maxsize=64)
def svec_index(k: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Clarabel's ``PSDTriangleConeT`` order: upper triangle by columns, off-diagonals scaled by sqrt(2).

    Parameters
    ----------
    k : int
        Order of the symmetric matrices.

    Returns
    -------
    I, J : ndarray of int
        Row and column of each ``svec`` entry.
    scale : ndarray
        ``1`` on the diagonal, ``sqrt(2)`` off it.
    """
    I = np.array([i for j in range(k) for i in range(j + 1)], dtype=np.intp)  # noqa: E741
    J = np.array([j for j in range(k) for i in range(j + 1)], dtype=np.intp)
    return I, J, np.where(I == J, 1.0, np.sqrt(2.0))
