"""Local frames, spherical coordinates, quaternions and the rigid fit (all batched, numpy only).

Conventions (docs/DEVELOPING.md, shared notes):

* Local frame ``<A, B, C>`` (definition 19.3.1): origin C, ``X = unit(C - B)``,
  ``Z = unit((B - A) x (C - B))``, ``Y = Z x X``. A frame is a rotation matrix whose
  *columns* are X, Y, Z, so ``world = R @ local`` and ``local = R.T @ world``.
* Spherical coordinates: ``v = rho (cos phi cos theta, cos phi sin theta, sin phi)`` with
  ``rho >= 0``, ``-pi < theta <= pi``, ``-pi/2 <= phi <= pi/2``.
* Quaternions are ``(w, x, y, z)`` (scalar first), unit length, and compose like matrices:
  ``matrix_from_quat(quat_mul(a, b)) == matrix_from_quat(a) @ matrix_from_quat(b)``.

Shapes: points and vectors are ``(n, 3)``, frames ``(n, 3, 3)``, quaternions ``(n, 4)``;
leading batch dimensions broadcast where noted.
"""

import numpy as np

from .errors import MorphError
from .tolerances import tol


def cross3(a, b):
    """a x b along the last axis (..., 3); the same values as np.cross, about twice as fast."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = ay * bz - az * by
    out[..., 1] = az * bx - ax * bz
    out[..., 2] = ax * by - ay * bx
    return out


def dot_rows(a, b):
    """Dot products of 3-vectors given as coordinate rows (3, ...): (x x' + y y') + z z'
    (one rounding order, whatever the memory layout; einsum's depends on it)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def dot3(a, b):
    """Dot products along the last axis of (..., d) arrays (component by component, as
    ``row_norm``; einsum over a length-3 axis is slower)."""
    total = a[..., 0] * b[..., 0]
    for i in range(1, a.shape[-1]):  # d components, not points
        total = total + a[..., i] * b[..., i]
    return total


# Products on long arrays go through einsum (without ``optimize``), never through 2-D
# ``@`` / np.dot / vdot / inner / linalg.norm of a vector: numpy hands those to BLAS, and
# OpenBLAS, given enough work, wakes its worker thread, which then spins for tens of
# milliseconds of CPU (and system time) after every call, more than the product costs.
# In Blender numpy is imported before the add-on, so OPENBLAS_NUM_THREADS cannot be relied
# on. Batched (N, 3, 3) matmuls are fine: each 3 x 3 product is too small to be threaded.

def rotate_points(points, rot):
    """``points @ swapaxes(rot, -1, -2)``: rows (..., n, d) turned by rotations (..., d, d)
    (batch axes broadcast), without BLAS (see above); equal to matmul up to rounding."""
    return np.einsum("...ij,...nj->...ni", rot, points)


def long_dot(a, b):
    """The dot product of two 1-D arrays, without BLAS (see above)."""
    return float(np.einsum("i,i->", a, b))


def hypot_unit(x, y):
    """sqrt(x^2 + y^2) for components of unit vectors (nothing to overflow): several times
    faster than np.hypot, to rounding the same."""
    total = x * x
    total += y * y
    return np.sqrt(total, out=total)


def row_norm(v):
    """|v| along the last axis, the same values as np.linalg.norm(v, axis=-1) bit for bit.

    The squares are summed component by component (as numpy's reduction does for a short
    axis), which avoids the slow reduction over a length-3 axis: ~3x faster on (n, 3).
    """
    v = np.asarray(v, dtype=np.float64)
    if not 0 < v.shape[-1] <= 8:  # numpy sums longer axes pairwise: use it
        return np.linalg.norm(v, axis=-1)
    total = v[..., 0] * v[..., 0]
    for i in range(1, v.shape[-1]):  # d <= 8 components, not points
        total = total + v[..., i] * v[..., i]
    return np.sqrt(total)


def bbox_diagonal(points):
    """Length of the bounding-box diagonal of points (n, d).

    Column by column: numpy reduces axis 0 of a C-ordered (n, 3) array several times more
    slowly than three contiguous columns; the result is the same.
    """
    pts = np.asarray(points, dtype=np.float64)
    cols = pts.T
    extent = np.array([col.max() - col.min() for col in cols])  # d columns, not n points
    return float(np.linalg.norm(extent))


#: Keys whose largest coordinate lies outside [2^-UNIT_RANGE, 2^UNIT_RANGE] are scaled into
#: range: squares of coordinates of 1e200 overflow, of 1e-200 underflow.
UNIT_RANGE = 60


def power_of_two_unit(*arrays):
    """1.0, or the power of two near the largest |coordinate| of ``arrays`` when that lies
    outside [2^-UNIT_RANGE, 2^UNIT_RANGE]. Dividing by a power of two and multiplying back
    is exact, and the engines' arithmetic commutes with it, so results do not change."""
    largest = max((float(np.max(np.abs(a))) if np.size(a) else 0.0) for a in arrays)
    if largest == 0.0 or not np.isfinite(largest):
        return 1.0
    exponent = int(np.frexp(largest)[1])
    return float(np.ldexp(1.0, exponent)) if abs(exponent) > UNIT_RANGE else 1.0


def real_array(x, name):
    """``x`` as a float64 array; MorphError naming ``name`` for anything that is not real
    numbers (complex values would lose their imaginary part silently, strings and ragged
    lists raise numpy's own errors)."""
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as err:
        raise MorphError(f"{name} must be an array of real numbers ({err})") from None
    if raw.dtype.kind not in "iuf":
        raise MorphError(f"{name} must hold real numbers, got {raw.dtype} values")
    return raw.astype(np.float64, copy=False)


def unit(v):
    """v / |v| along the last axis; zero vectors stay zero (never NaN)."""
    v = np.asarray(v, dtype=np.float64)
    norm = row_norm(v)[..., None]
    safe = np.where(norm > 0.0, norm, 1.0)
    return np.where(norm > 0.0, v / safe, 0.0)


def any_perpendicular(x):
    """A unit vector perpendicular to each unit vector in ``x`` (n, 3), chosen stably."""
    x = np.asarray(x, dtype=np.float64)
    # cross with the world axis least aligned with x
    axis = np.zeros_like(x)
    idx = np.argmin(np.abs(x), axis=-1)
    np.put_along_axis(axis, idx[..., None], 1.0, axis=-1)
    return unit(np.cross(x, axis))


def frame_from_points(a, b, c, sin_tol=None):
    """Local frames ``<A, B, C>`` of definition 19.3.1, batched.

    Parameters
    ----------
    a, b, c : array_like (n, 3)
        The three points of each frame; the origin is c (not returned).
    sin_tol : float, optional
        Below this |sin| of the angle between B - A and C - B the frame is undefined
        (default ``tol.collinear_sin``).

    Returns
    -------
    R : ndarray (n, 3, 3)
        Rotation matrices with columns X, Y, Z (right-handed, det = +1). Where the frame is
        undefined R is still a finite rotation: X = unit(C - B) (or the world x axis if
        C == B) and Z an arbitrary perpendicular; callers substitute their own fallback
        (the chapter reuses the previous frame).
    valid : ndarray (n,) bool
        False where A, B, C are collinear or an edge has zero length.
    """
    if sin_tol is None:
        sin_tol = tol.collinear_sin
    a, b, c = (np.asarray(p, dtype=np.float64) for p in (a, b, c))
    e_prev = b - a
    e_next = c - b
    x = unit(e_next)
    cross = np.cross(e_prev, e_next)
    lengths = row_norm(e_prev) * row_norm(e_next)
    cross_norm = row_norm(cross)
    valid = (lengths > 0.0) & (cross_norm > sin_tol * lengths)
    no_x = row_norm(e_next) == 0.0
    x = np.where(no_x[..., None], np.array([1.0, 0.0, 0.0]), x)
    z = np.where(valid[..., None], unit(cross), any_perpendicular(x))
    # re-orthogonalize: z is exactly perpendicular to x only up to rounding
    z = unit(z - np.sum(z * x, axis=-1, keepdims=True) * x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1), valid


def to_spherical(local):
    """Spherical coordinates (rho, theta, phi) of local vectors (n, 3).

    theta in (-pi, pi] (atan2's -pi is mapped to pi), phi in [-pi/2, pi/2]; a zero vector
    gives (0, 0, 0).
    """
    local = np.asarray(local, dtype=np.float64)
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    rho = row_norm(local)
    theta = np.arctan2(y, x)
    theta = np.where(theta == -np.pi, np.pi, theta)
    phi = np.arctan2(z, np.hypot(x, y))
    return rho, theta, phi


def from_spherical(rho, theta, phi):
    """Local vectors (n, 3) from spherical coordinates (arrays broadcast together)."""
    rho, theta, phi = np.broadcast_arrays(
        *(np.asarray(v, dtype=np.float64) for v in (rho, theta, phi))
    )
    cp = np.cos(phi)
    return np.stack(
        [rho * cp * np.cos(theta), rho * cp * np.sin(theta), rho * np.sin(phi)], axis=-1
    )


# --- quaternions --------------------------------------------------------------------------


def quat_normalize(q):
    """Unit quaternions (..., 4), with the sign chosen so that w >= 0."""
    q = unit(q)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_mul(a, b):
    """Hamilton product a * b of quaternions (..., 4) (broadcasting)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))  # filled in place: no np.stack
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def quat_conj(q):
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def matrix_from_quat(q):
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) (normalized first)."""
    q = unit(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


#: Per pivot choice of ``quat_from_matrix``, its candidate row (w, x, y, z) as indices into
#: the shared entries (pivots 0-3, then m21 - m12, m02 - m20, m10 - m01, m01 + m10,
#: m02 + m20, m12 + m21).
_QUAT_CANDIDATE_ROWS = np.array([[0, 4, 5, 6], [4, 1, 7, 8], [5, 7, 2, 9], [6, 8, 9, 3]])


def quat_from_matrix(m):
    """Unit quaternions (..., 4), w >= 0, of rotation matrices (..., 3, 3).

    Shepperd's method: of the four algebraically equal formulas it uses, per matrix, the one
    with the largest pivot, so it is accurate for every rotation (also angle ~ pi).
    """
    m = np.asarray(m, dtype=np.float64)
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # the candidate rows 4 * (w, x, y, z) * pivot of the four pivot choices share their
    # entries: four pivots (the diagonal) and six sums and differences, each computed once
    entries = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22,
                        1 - m00 - m11 + m22, m21 - m12, m02 - m20, m10 - m01, m01 + m10,
                        m02 + m20, m12 + m21], axis=-1)
    best = np.argmax(entries[..., :4], axis=-1)
    q = np.take_along_axis(entries, _QUAT_CANDIDATE_ROWS[best], axis=-1)
    return quat_normalize(q)


def quat_slerp(q0, q1, t):
    """Spherical linear interpolation of unit quaternions along the shorter arc.

    q0, q1 : (..., 4); t : scalar or array broadcasting against the leading dimensions.
    Exact at t = 0 (q0) and t = 1 (q1, up to sign); stable for nearly equal quaternions.
    """
    q0 = unit(q0)
    q1 = unit(q1)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)  # shorter arc
    # angle between the 4-vectors, accurate also for tiny angles
    omega = 2.0 * np.arctan2(
        row_norm(q1 - q0)[..., None],
        row_norm(q1 + q0)[..., None],
    )
    # sin(a w) / sin(w) = a sinc(a w) / sinc(w), well defined as w -> 0
    s = np.sinc(omega / np.pi)
    w0 = (1.0 - t) * np.sinc((1.0 - t) * omega / np.pi) / s
    w1 = t * np.sinc(t * omega / np.pi) / s
    return unit(w0 * q0 + w1 * q1)


# --- the prefix scan of quaternions ------------------------------------------------------
#
# Chains of rotations (a polyline's frames, runs of degenerate steps) are multiplied as
# complex pairs: w + x i + y j + z k is (w + x i) + (y + z i) j, so a product is four complex
# products, and numpy works on two complex arrays instead of four float ones.

#: Longest block of ``prefix_product_pairs`` (it uses about the cube root of the chain
#: length): long enough that the Python steps are few, short enough that the per-step rows
#: of all blocks stay in cache.
PREFIX_BLOCK = 64

#: Blocks per tile when ``prefix_product_pairs`` transposes to and from its step-major layout.
_TILE = 256


def quat_to_pairs(q):
    """Complex pairs (2, ...) (w + x i, y + z i) of quaternions (..., 4) (w, x, y, z)."""
    q = np.asarray(q, dtype=np.float64)
    return np.stack([q[..., 0] + 1j * q[..., 1], q[..., 2] + 1j * q[..., 3]])


def quat_from_pairs(pairs):
    """Quaternions (..., 4) (w, x, y, z) from complex pairs (2, ...) (w + x i, y + z i)."""
    return np.stack([pairs[0].real, pairs[0].imag, pairs[1].real, pairs[1].imag], axis=-1)


def quat_mul_pairs(a, c, out):
    """Quaternion products a * c of complex pairs (2, ...) into ``out`` (may be c):
    (a1 + a2 j)(c1 + c2 j) = (a1 c1 - a2 conj(c2)) + (a1 c2 + a2 conj(c1)) j."""
    a1, a2 = a
    c1, c2 = c
    first = a1 * c1 - a2 * np.conj(c2)
    out[1] = a1 * c2 + a2 * np.conj(c1)
    out[0] = first
    return out


def normalize_pairs(q):
    """Scale quaternion pairs (2, ...) to unit length, in place."""
    w, x, y, z = q[0].real, q[0].imag, q[1].real, q[1].imag
    q /= np.sqrt(w * w + x * x + y * y + z * z)


def prefix_product_pairs(q, block=None):
    """Inclusive prefix products along the last axis of quaternion pairs (2, T, n): T
    independent chains of n rotations. Returns unit pairs (2, T, n).

    A blocked scan: the chains are cut into blocks of ``block`` steps (default: about the
    cube root of n, at most PREFIX_BLOCK) laid out step-major (2, block, T, blocks), all
    blocks are scanned at once (one vectorized step per position in a block), the block
    totals are scanned the same way (recursively), and each block row is multiplied by the
    product of the blocks before it and normalized while it is in cache. A few cube roots of
    n numpy steps instead of n Python steps; rounding drift stays at ~1e-16 per factor.
    """
    _, T, n = q.shape
    if block is None:
        block = int(min(PREFIX_BLOCK, max(2, round(n ** (1.0 / 3.0)))))
    nb = -(-n // block)
    if nb <= 1:
        scan = np.moveaxis(q, 2, 1).astype(np.complex128)  # (2, n, T), a copy
    else:
        padded = np.empty((2, T, nb * block), dtype=np.complex128)
        padded[:, :, :n] = q
        padded[0, :, n:] = 1.0
        padded[1, :, n:] = 0.0
        blocks = padded.reshape(2, T, nb, block)
        scan = np.empty((2, block, T, nb), dtype=np.complex128)
        for j in range(0, nb, _TILE):  # tiles of blocks: a cache-friendly transpose
            scan[..., j:j + _TILE] = blocks[:, :, j:j + _TILE].transpose(0, 3, 1, 2)
    steps = scan.shape[1]
    for k in range(1, steps):
        quat_mul_pairs(scan[:, k - 1], scan[:, k], out=scan[:, k])
    if nb > 1:
        before = np.empty((2, T, nb), dtype=np.complex128)
        before[0, :, 0], before[1, :, 0] = 1.0, 0.0
        before[:, :, 1:] = prefix_product_pairs(scan[:, -1, :, :-1])
    for k in range(steps):  # step by step: the rows stay in cache
        row = scan[:, k]
        if nb > 1:
            quat_mul_pairs(before, row, out=row)
        normalize_pairs(row)
    if nb <= 1:
        return np.moveaxis(scan, 1, 2)
    for j in range(0, nb, _TILE):
        blocks[:, :, j:j + _TILE] = scan[..., j:j + _TILE].transpose(0, 2, 3, 1)
    return padded[:, :, :n]


def quat_prefix_product(q, block=None):
    """Inclusive prefix products ``q[0] * q[1] * ... * q[k]`` of quaternions (n, ..., 4),
    normalized.

    The products run along axis 0 (extra axes are independent chains, e.g. times); the scan
    is ``prefix_product_pairs`` (``block`` as there).
    """
    q = np.asarray(q, dtype=np.float64)
    n, rest = q.shape[0], q.shape[1:-1]
    chains = np.moveaxis(q, 0, -2).reshape((-1, n, 4))  # (T, n, 4)
    scanned = quat_from_pairs(prefix_product_pairs(quat_to_pairs(chains), block))
    return np.moveaxis(scanned.reshape(rest + (n, 4)), -2, 0)


# --- rigid fit ----------------------------------------------------------------------------


def rigid_fit(src, dst, weights=None):
    """Least-squares proper rigid motion (Kabsch): ``dst ~ src @ R.T + t``.

    Parameters
    ----------
    src, dst : array_like (..., n, d), d = 2 or 3
        Corresponding point sets (leading batch dimensions allowed).
    weights : array_like (..., n), optional
        Non-negative weights (default: all 1).

    Returns
    -------
    R : ndarray (..., d, d)
        Rotation with det = +1 (never a reflection).
    t : ndarray (..., d)

    Raises
    ------
    MorphError
        For mismatched shapes, non-finite values or weights summing to zero.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim < 2:
        raise MorphError(
            f"rigid_fit: src and dst must have the same shape (..., n, d), got "
            f"{src.shape} and {dst.shape}"
        )
    if not (np.all(np.isfinite(src)) and np.all(np.isfinite(dst))):
        raise MorphError("rigid_fit: points must be finite")
    if weights is None:
        w = np.ones(src.shape[:-1])
    else:
        w = np.broadcast_to(np.asarray(weights, dtype=np.float64), src.shape[:-1])
        if np.any(w < 0.0) or not np.all(np.isfinite(w)):
            raise MorphError("rigid_fit: weights must be finite and non-negative")
    wsum = np.sum(w, axis=-1, keepdims=True)
    if np.any(wsum <= 0.0):
        raise MorphError("rigid_fit: weights sum to zero")
    wn = (w / wsum)[..., None]
    c_src = np.sum(wn * src, axis=-2)
    c_dst = np.sum(wn * dst, axis=-2)
    a = src - c_src[..., None, :]
    b = dst - c_dst[..., None, :]
    h = np.swapaxes(a * wn, -1, -2) @ b  # (..., d, d) = sum w a b^T
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)))
    d = np.where(d == 0.0, 1.0, d)
    dim = src.shape[-1]
    corr = np.ones(src.shape[:-2] + (dim,))
    corr[..., -1] = d
    r = np.swapaxes(vt, -1, -2) @ (corr[..., :, None] * np.swapaxes(u, -1, -2))
    t = c_dst - np.einsum("...ij,...j->...i", r, c_src)
    return r, t


# --------------------------------------------------------------------------- planes


#: Rows per block of the scatter matrix in ``common_plane`` (small temporaries stay cached).
SCATTER_BLOCK = 8192


def scatter(point_sets):
    """Mean (3,) and scatter matrix sum (p - mean)(p - mean)^T (3, 3) of point sets (n, 3).

    Summed in blocks about the first point (so the mean's correction cancels nothing), no
    copy of all points is made."""
    ref = point_sets[0][0]
    total, count = np.zeros(3), 0
    scatter = np.zeros((3, 3))
    for pts in point_sets:
        for i in range(0, len(pts), SCATTER_BLOCK):  # blocks, not points
            block = pts[i:i + SCATTER_BLOCK] - ref
            total += block.sum(axis=0)
            scatter += block.T @ block
        count += len(pts)
    offset = total / count
    return ref + offset, scatter - count * np.outer(offset, offset)


def scatter_rows(row_sets):
    """``scatter`` of point sets given as coordinate rows (..., 3, k) (axis -2: x, y, z)."""
    ref = row_sets[0].reshape(-1, 3, row_sets[0].shape[-1])[0, :, 0].copy()
    total, count = np.zeros(3), 0
    scatter = np.zeros((3, 3))
    for rows in row_sets:
        for block in rows.reshape(-1, 3, rows.shape[-1]):  # point slots, not points
            centred = block - ref[:, None]
            total += centred.sum(axis=1)
            scatter += centred @ centred.T
            count += block.shape[-1]
    offset = total / count
    return ref + offset, scatter - count * np.outer(offset, offset)


def common_plane(p0, p1):
    """(origin (3,), axes (2, 3)) of a plane holding both point sets (n, 3), or None."""
    return plane_of(*scatter((p0, p1)), lambda: np.concatenate([p0, p1]))


def plane_of(origin, scatter, points):
    """``common_plane`` from the points' mean and scatter matrix; ``points()`` gives all of
    them (called only for nearly planar keys)."""
    # cheap early out for clearly non-planar keys: the eigenvalues of the 3 x 3 scatter
    # matrix are the squared singular values up to ~1e-16 of the largest, so a ratio above
    # 1e-8 means sv[2] / sv[0] > ~1e-4, far above tol.planar (same decision, no SVD)
    ev = np.linalg.eigvalsh(scatter)
    if ev[0] > 1e-8 * max(float(ev[2]), 1e-300):
        return None
    centred = points() - origin
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    size = max(float(sv[0]), 1e-300)  # singular values: rms spread along each axis
    if sv[2] > tol.planar * size or sv[1] <= tol.planar * size:
        return None  # not planar, or collinear (no unique plane)
    return origin, vt[:2]
