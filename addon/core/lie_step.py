"""The frame solves' warm start rule and their linearized rotation-averaging step.

Shared by the whole-mesh frame solve (``MeshClosure.solve_frames``) and the repair's local
one (``mesh_repair.solve_frames_local``): each pair's disagreement of the frames with its
relative rotation, as a rotation vector c_kl, clipped and weighted; then the turns u that
minimize sum w_kl |u_l - u_k - c_kl|^2 (the scalar weighted dual Laplacian, for three
right-hand sides, solved loosely: a warm start only); the solve takes the turned frames
when their residual is clearly lower than the start's.
"""

import numpy as np

from . import sparse

#: A later warm start of the frame solve replaces an earlier one only when its residual is
#: lower by this fraction (of the earlier's, plus this of a unit residual's scale): far above
#: the rounding of a residual, far below a difference the solve would notice.
WARM_START_MARGIN = 1e-6
#: Clip of a pair's disagreement (radians): a fold's pair (up to 180 degrees) must not turn
#: its neighbourhood; relative tolerance and iteration cap of the step's scalar solve.
LIE_STEP_CLIP = 1.5
LIE_STEP_TOL = 1e-2
LIE_STEP_MAXITER = 20
#: Per-pair 3 x 3 products are formed in blocks of this many pairs (their temporaries would
#: otherwise set the memory peak of a solve).
PAIR_CHUNK = 1 << 15


def clearly_lower(norm, than, scale):
    """Whether a warm start's residual ``norm`` is clearly below ``than`` (``scale``: a
    unit residual's), by ``WARM_START_MARGIN``: two starts as good within rounding (a rigid
    motion of the keys changes which is lower) keep the first."""
    return norm < than - WARM_START_MARGIN * (than + scale)


def averaging_turns(c, weight, row_k, row_l, n, matvec, precond, held=None):
    """Turns u (3, n) (rotation vectors as rows) of one linearized averaging step.

    ``c`` (3, P): each pair's disagreement C_kl = F_k R_kl F_l^T as a rotation vector,
    scaled here by ``weight`` (P,) and clipped to ``LIE_STEP_CLIP``; ``row_k``, ``row_l``
    (P,): the pairs' rows of the system (-1: a held triangle, whose u is 0); ``matvec`` and
    ``precond``: the dual Laplacian of the free rows and its multigrid, on rows (3, n);
    ``held``: rows of the system to keep at zero. Returns (u, the PCG's CGInfo)."""
    angle = np.sqrt(np.einsum("it,it->t", c, c))
    c = c * (weight * np.minimum(1.0, LIE_STEP_CLIP / np.where(angle > 0, angle, 1.0)))
    to_l, to_k = row_l >= 0, row_k >= 0
    rhs = np.stack([np.bincount(row_l[to_l], c[j, to_l], n)
                    - np.bincount(row_k[to_k], c[j, to_k], n) for j in range(3)])
    if held is not None:
        rhs[:, held] = 0.0
    return sparse.pcg(matvec, rhs, precond=precond, tol=LIE_STEP_TOL,
                      maxiter=LIE_STEP_MAXITER, rhs_first=True)
