"""Sparse factorisations of the symmetric positive definite systems of the map.

The Gauss-Newton steps (:mod:`.gauss_newton`) and the smooth corrections (:mod:`.density_step`)
solve systems whose matrices have the pattern of the mesh's vertex adjacency. They are factored
by SuperLU in a minimum-degree order of ``A + A^T`` without pivoting (a Cholesky factorisation
in all but name). Minimum degree breaks its ties by index, and with the index order of a
subdivided mesh (each level's edge midpoints appended after the coarser level's vertices) its
orderings fill badly: on a 163 842-vertex icosphere a factorisation took about 170 CPU seconds.
The rows are therefore renumbered first by reverse Cuthill-McKee (Cuthill & McKee 1969; George
1971), which follows the surface band by band, and the same factorisation then takes about 2 s.

References: E. Cuthill, J. McKee, "Reducing the bandwidth of sparse symmetric matrices", Proc.
24th ACM National Conference (1969) 157-172; A. George, "Computer implementation of the finite
element method", PhD thesis, Stanford (1971).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import reverse_cuthill_mckee

__all__ = ["SPDFactor"]


class SPDFactor:
    """A factorisation of a sparse symmetric positive definite matrix, in a renumbering of its rows.

    Parameters
    ----------
    A : (n, n) sparse, symmetric positive definite.

    Raises
    ------
    RuntimeError
        From SuperLU, if the matrix is singular.
    """

    def __init__(self, A: sp.spmatrix) -> None:
        csr = sp.csr_matrix(A)
        self.perm = reverse_cuthill_mckee(csr, symmetric_mode=True)
        permuted = csr[self.perm][:, self.perm].tocsc()
        self.lu = spla.splu(permuted, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                            options={"SymmetricMode": True})

    def solve(self, b: np.ndarray) -> np.ndarray:
        """The solution ``x`` of ``A x = b``, ``b`` of shape ``(n,)``."""
        x = np.empty_like(b, dtype=np.float64)
        x[self.perm] = self.lu.solve(np.asarray(b, dtype=np.float64)[self.perm])
        return x
