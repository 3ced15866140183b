"""Sparse matrices and PCG, checked against dense numpy (np.linalg.solve, explicit products)."""

import numpy as np
import pytest

from addon.core.sparse import (
    AggregationAMG,
    AnchoredPattern,
    BlockELLMatrix,
    ChebyshevSolve,
    ComponentBlockMatrix,
    CSRMatrix,
    block_jacobi,
    filter_weak,
    jacobi,
    pcg,
    spmatmul,
    symmetric_product,
    transpose,
)


def random_coo(rng, n_rows, n_cols, nnz):
    rows = rng.integers(0, n_rows, nnz)
    cols = rng.integers(0, n_cols, nnz)
    return rows, cols, rng.standard_normal(nnz)


def dense_of(rows, cols, vals, shape):
    dense = np.zeros(shape)
    np.add.at(dense, (rows, cols), vals)  # duplicates summed, independently of from_coo
    return dense


def grid_laplacian(k, fixed=(0,)):
    """Graph Laplacian of a k x k triangulated grid with Dirichlet rows at ``fixed``."""
    idx = np.arange(k * k).reshape(k, k)
    e = np.r_[np.c_[idx[:, :-1].ravel(), idx[:, 1:].ravel()],
              np.c_[idx[:-1].ravel(), idx[1:].ravel()],
              np.c_[idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()]]
    ones = np.ones(len(e))
    lap = CSRMatrix.from_coo(np.r_[e[:, 0], e[:, 1], e[:, 0], e[:, 1]],
                             np.r_[e[:, 1], e[:, 0], e[:, 0], e[:, 1]],
                             np.r_[-ones, -ones, ones, ones], (k * k, k * k))
    return lap.with_fixed(list(fixed))


def test_from_coo_sums_duplicates_and_matvec_matches_dense():
    rng = np.random.default_rng(0)
    rows, cols, vals = random_coo(rng, 40, 30, 300)  # many duplicates, some empty rows
    rows[rows == 7] = 8  # make sure row 7 is empty
    a = CSRMatrix.from_coo(rows, cols, vals, (40, 30))
    dense = dense_of(rows, cols, vals, (40, 30))
    assert np.allclose(a.toarray(), dense)
    x = rng.standard_normal((30, 4))
    assert np.allclose(a.matvec(x), dense @ x)
    assert np.allclose(a.matvec(x[:, 0]), dense @ x[:, 0])
    assert np.allclose(a.matvec(x[:, :1]), dense @ x[:, :1])


def test_long_rows_overflow_the_padded_slots():
    """A few long rows (high-valence vertices, a coarse level's rows) do not pad every row to
    their length: the padded product keeps a few slots a row and sums the rest by reduceat;
    a matrix of mostly empty rows goes through reduceat alone. Both against the dense product."""
    rng = np.random.default_rng(1)
    rows = np.r_[np.zeros(100, int), rng.integers(1, 60, 240)]  # row 0: > ELL_MAX_ROW
    cols = rng.integers(0, 50, rows.size)
    vals = rng.standard_normal(rows.size)
    a = CSRMatrix.from_coo(rows, cols, vals, (60, 50))
    n_slots = a._ell()[0].shape[0]
    assert a._ell()[2] is not None and n_slots < np.diff(a.indptr).max()
    dense = dense_of(rows, cols, vals, (60, 50))
    x = rng.standard_normal((50, 3))
    assert np.allclose(a.matvec(x), dense @ x)
    assert np.allclose(a.matvec(x[:, 0]), dense @ x[:, 0])
    assert np.allclose(a.matvec(x.reshape(50, 3, 1)), (dense @ x).reshape(60, 3, 1))
    assert np.allclose(a.matvec_columns(x.T), (dense @ x).T)
    low = a.astype(np.float32)  # a preconditioner's copy: int32 slot columns, same product
    assert low._ell()[0].dtype == np.int32 and a._ell()[0].dtype == np.intp
    assert np.allclose(low.matvec_columns(x.T.astype(np.float32)), (dense @ x).T, rtol=1e-4,
                       atol=1e-4 * np.abs(dense @ x).max())
    # one long row among empty ones: slots would be mostly padding
    one_row = CSRMatrix.from_coo(np.zeros(40, int), np.arange(40), rng.standard_normal(40),
                                 (100, 50))
    assert one_row._ell() is None
    assert np.allclose(one_row.matvec(x), one_row.toarray() @ x)
    assert np.allclose(one_row.matvec_columns(x.T), (one_row.toarray() @ x).T)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_compacted_matrix_keeps_its_entries_once_and_gives_them_back_to_the_bit(dtype):
    """A compacted matrix (kept for its products) drops its CSR arrays at its first product,
    padded rows and overflowing ones alike, and rebuilds them from the slots exactly as they
    were (to_coo, toarray, diagonal, transposes and Galerkin products of a copy never
    compacted agree to the bit); its products stay the dense ones. A matrix whose products do
    not pad keeps its arrays."""
    rng = np.random.default_rng(41)
    rows = np.r_[np.zeros(100, int), rng.integers(1, 60, 400)]  # row 0 overflows the slots
    cols = rng.integers(0, 60, rows.size)
    vals = rng.standard_normal(rows.size)
    plain = CSRMatrix.from_coo(rows, cols, vals, (60, 60)).astype(dtype)
    kept = CSRMatrix.from_coo(rows, cols, vals, (60, 60)).astype(dtype).compact()
    assert kept._indices is not None  # no product yet: nothing dropped
    x = rng.standard_normal((3, 60)).astype(dtype)
    dense = dense_of(rows, cols, vals, (60, 60))
    tol = 1e-12 if dtype == np.float64 else 1e-4
    assert np.allclose(kept.matvec_columns(x), x @ dense.T, rtol=tol, atol=tol * 60)
    assert kept._ell()[2] is not None  # some entries in the overflow
    assert kept._indices is None and kept._data is None
    assert kept.dtype == dtype and kept.nnz == plain.nnz
    for got, want in zip(kept.to_coo(), plain.to_coo()):
        assert got.dtype == want.dtype and np.array_equal(got, want)
    assert np.array_equal(kept.toarray(), plain.toarray())
    assert np.array_equal(kept.diagonal(), plain.diagonal())
    assert np.array_equal(transpose(kept).data, transpose(plain).data)
    other = CSRMatrix.from_coo(cols, rows, rng.standard_normal(rows.size), (60, 60))
    for a, b in ((kept, other), (other, kept)):
        got, want = spmatmul(a, b), spmatmul(*(plain if m is kept else m for m in (a, b)))
        assert np.array_equal(got.indices, want.indices) and np.array_equal(got.data, want.data)
    assert np.array_equal(kept.matvec(x.T), plain.matvec(x.T))
    # already multiplied by: dropped at once
    again = CSRMatrix.from_coo(rows, cols, vals, (60, 60))
    again.matvec(x[0].astype(np.float64))
    assert again.compact()._indices is None
    # one long row among empty ones: no padded layout, so nothing to drop
    one_row = CSRMatrix.from_coo(np.zeros(40, int), np.arange(40), rng.standard_normal(40),
                                 (100, 60)).compact()
    assert np.allclose(one_row.matvec(x[0].astype(np.float64)),
                       one_row.toarray() @ x[0].astype(np.float64))
    assert one_row._indices is not None


def test_multigrid_operators_are_compacted_and_the_callers_matrix_is_not():
    """A multigrid holds its own level matrices, prolongators and restrictions for their
    products alone; the matrix it was given stays whole (a float64 multigrid's finest level
    is that matrix), and a multigrid of another matrix on its prolongators is still the
    Galerkin one (dense check)."""
    lap = weighted_grid_laplacian(30, np.ones)
    amg = AggregationAMG(lap, coarse_size=20, dtype=np.float64)
    b = np.random.default_rng(42).standard_normal((lap.shape[0], 2))
    b[0] = 0.0
    x, info = pcg(lap.matvec, b, precond=amg, tol=1e-10)
    assert info.converged and np.allclose(lap.toarray() @ x, b, atol=1e-8)
    assert amg.levels[0][0] is lap and lap._indices is not None
    for level, (a_l, _, _, p_l, r_l) in enumerate(amg.levels):
        for m in ((p_l, r_l) if level == 0 else (a_l, p_l, r_l)):
            assert m._indices is None and m._data is None
    rng = np.random.default_rng(43)
    other = weighted_grid_laplacian(30, lambda m: 10.0 ** rng.uniform(-1.0, 1.0, m))
    fine = other.toarray()
    for a_l, _, _, p_l, _ in amg.with_matrix(other).levels:
        assert np.allclose(a_l.toarray(), fine, rtol=1e-12, atol=1e-12 * np.abs(fine).max())
        fine = p_l.toarray().T @ fine @ p_l.toarray()


@pytest.mark.parametrize("chunk", [1, 7, 64, 10 ** 6])
def test_products_in_chunks_of_rows_are_the_dense_products(monkeypatch, chunk):
    """The products work a chunk of rows at a time: whatever the chunk (one row, a chunk
    that does not divide the rows, one chunk for all), the padded scalar product with its
    overflow, in float64 and float32, and the component-major block product, each with
    several right-hand sides, equal the dense products."""
    monkeypatch.setattr(CSRMatrix, "MATVEC_CHUNK", chunk)
    monkeypatch.setattr(ComponentBlockMatrix, "MATVEC_CHUNK", chunk)
    rng = np.random.default_rng(7)
    rows = np.r_[np.full(50, 3), rng.integers(0, 90, 400)]  # row 3 overflows its slots
    cols = rng.integers(0, 70, rows.size)
    vals = rng.standard_normal(rows.size)
    a = CSRMatrix.from_coo(rows, cols, vals, (90, 70))
    assert a._ell()[2] is not None
    dense = dense_of(rows, cols, vals, (90, 70))
    xt = rng.standard_normal((5, 70))
    assert np.allclose(a.matvec_columns(xt), xt @ dense.T)
    low = a.astype(np.float32)
    assert np.allclose(low.matvec_columns(xt.astype(np.float32)), xt @ dense.T, rtol=1e-4,
                       atol=1e-4 * np.abs(xt @ dense.T).max())
    matrix, block_dense = connection_laplacian(rng, 45, 120)
    x = rng.standard_normal((45 * 3, 2))
    assert np.allclose(matrix.matvec(as_component(x, 2)), as_component(block_dense @ x, 2))


def test_from_coo_rejects_out_of_range():
    with pytest.raises(ValueError, match="outside the shape"):
        CSRMatrix.from_coo([0, 3], [0, 0], [1.0, 1.0], (3, 3))


def test_diagonal_transpose_spmatmul():
    rng = np.random.default_rng(2)
    a = CSRMatrix.from_coo(*random_coo(rng, 20, 15, 80), (20, 15))
    b = CSRMatrix.from_coo(*random_coo(rng, 15, 12, 60), (15, 12))
    assert np.allclose(transpose(a).toarray(), a.toarray().T)
    assert np.allclose(spmatmul(a, b).toarray(), a.toarray() @ b.toarray())
    sq = CSRMatrix.from_coo(*random_coo(rng, 10, 10, 50), (10, 10))
    assert np.allclose(sq.diagonal(), np.diag(sq.toarray()))


def test_edge_laplacian_and_with_fixed_equal_their_coo_builds():
    """The Laplacian built from its off-diagonal half and the Dirichlet elimination without a
    sort give the matrices that from_coo builds from all their triplets: the same pattern,
    the same entries to rounding (repeated edges, a node on no edge, fixed rows next to each
    other and the last row fixed)."""
    rng = np.random.default_rng(12)
    n = 30
    a = rng.integers(0, n - 1, 120)  # node n - 1 is on no edge
    b = (a + rng.integers(1, 4, a.size)) % (n - 1)
    w = rng.random(a.size) + 0.1
    lap = CSRMatrix.edge_laplacian(a, b, w, n)
    ref = CSRMatrix.from_coo(np.r_[a, b, a, b], np.r_[b, a, a, b], np.r_[-w, -w, w, w], (n, n))
    assert np.array_equal(lap.indptr, ref.indptr) and np.array_equal(lap.indices, ref.indices)
    assert np.allclose(lap.data, ref.data, rtol=1e-14, atol=0.0)
    assert np.diff(lap.indptr)[n - 1] == 0
    fixed = [3, 4, 5, 17, n - 1]
    constrained = lap.with_fixed(fixed)
    dense = ref.toarray()
    dense[fixed] = 0.0
    dense[:, fixed] = 0.0
    dense[fixed, fixed] = 1.0
    rows, cols = np.nonzero(dense)
    expected = CSRMatrix.from_coo(rows, cols, dense[rows, cols], (n, n))
    assert np.array_equal(constrained.indptr, expected.indptr)
    assert np.array_equal(constrained.indices, expected.indices)
    assert np.allclose(constrained.toarray(), dense, rtol=1e-14, atol=0.0)
    with pytest.raises(ValueError, match="edge end outside"):
        CSRMatrix.edge_laplacian([0], [n], [1.0], n)


def test_anchored_pattern_builds_from_coo_with_fixed_to_the_bit():
    """The pattern kept for one graph gives, for any values on its entries, the matrix that
    from_coo and with_fixed build from scratch, bit for bit (repeated entries, a fixed row
    with entries and one without, a node on no entry)."""
    rng = np.random.default_rng(21)
    n = 25
    rows = rng.integers(0, n - 1, 150)  # node n - 1 is on no entry
    cols = rng.integers(0, n - 1, 150)
    fixed = [0, 7, 8, n - 1]
    pattern = AnchoredPattern(rows, cols, n, fixed)
    for _ in range(3):
        values = rng.standard_normal(rows.size)
        got = pattern.anchored(values)
        ref = CSRMatrix.from_coo(rows, cols, values, (n, n)).with_fixed(fixed)
        for name in ("indptr", "indices", "data"):
            assert np.array_equal(getattr(got, name), getattr(ref, name)), name
        assert got.shape == ref.shape


def test_with_fixed_gives_the_constrained_solution():
    lap = grid_laplacian(6, fixed=())
    fixed = [0, 17]
    constrained = lap.with_fixed(fixed)
    dense = lap.toarray()
    rng = np.random.default_rng(3)
    b = rng.standard_normal(36)
    value = np.zeros(36)
    value[fixed] = [1.0, -2.0]
    rhs = b - dense @ value
    rhs[fixed] = value[fixed]
    x, info = pcg(constrained.matvec, rhs[:, None], tol=1e-13, maxiter=500)
    free = np.setdiff1d(np.arange(36), fixed)
    # independent: solve the free block densely
    ref = np.linalg.solve(dense[np.ix_(free, free)], (b - dense @ value)[free])
    assert info.converged
    assert np.allclose(x[free, 0], ref, atol=1e-9)
    assert np.allclose(x[fixed, 0], value[fixed])


def test_block_ell_matches_dense():
    rng = np.random.default_rng(4)
    n, b = 12, 3
    rows = rng.integers(0, n, 30)
    cols = (rows + rng.integers(1, n, 30)) % n  # off-diagonal
    keep = np.unique(rows * n + cols, return_index=True)[1]
    rows, cols = rows[keep], cols[keep]
    nbr, slot, row = BlockELLMatrix.slots(rows, cols, n)
    off = rng.standard_normal((rows.size, b, b))
    blocks = np.zeros((nbr.shape[0], n, b, b))
    blocks[slot, row] = off
    diag = rng.standard_normal((n, b, b))
    m = BlockELLMatrix(diag, nbr, blocks)
    dense = np.zeros((n * b, n * b))
    for i in range(n):
        dense[i * b:(i + 1) * b, i * b:(i + 1) * b] = diag[i]
    for k in range(rows.size):
        dense[rows[k] * b:(rows[k] + 1) * b, cols[k] * b:(cols[k] + 1) * b] += off[k]
    x = rng.standard_normal((n, b, 2))
    assert np.allclose(m.matvec(x).reshape(n * b, 2), dense @ x.reshape(n * b, 2))
    assert np.allclose(m.matvec(x[..., 0]).reshape(-1), dense @ x[..., 0].reshape(-1))


def test_component_block_matrix_matches_dense():
    """The component-major layout: vectors (m, b, n), blocks (b, b, S, n); diagonal blocks
    given as multiples of the identity (n,) or in full (b, b, n)."""
    rng = np.random.default_rng(14)
    n, b = 15, 3
    rows = rng.integers(0, n, 40)
    cols = (rows + rng.integers(1, n, 40)) % n
    keep = np.unique(rows * n + cols, return_index=True)[1]
    rows, cols = rows[keep], cols[keep]
    nbr, slot, row = BlockELLMatrix.slots(rows, cols, n)
    off = rng.standard_normal((rows.size, b, b))
    blocks = np.zeros((b, b, nbr.shape[0], n))
    blocks[:, :, slot, row] = np.transpose(off, (1, 2, 0))
    dense_off = np.zeros((n * b, n * b))
    for k in range(rows.size):
        dense_off[rows[k] * b:(rows[k] + 1) * b, cols[k] * b:(cols[k] + 1) * b] += off[k]
    x = rng.standard_normal((2, b, n))
    flat = np.transpose(x, (2, 1, 0)).reshape(n * b, 2)  # row-major (n b, m)
    scalar = rng.random(n) + 1.0
    full = rng.standard_normal((n, b, b))
    for diag, dense_diag in ((scalar, np.kron(np.diag(scalar), np.eye(b))),
                             (np.transpose(full, (1, 2, 0)),
                              np.block([[full[i] if i == j else np.zeros((b, b))
                                         for j in range(n)] for i in range(n)]))):
        got = ComponentBlockMatrix(diag, nbr, blocks).matvec(x)
        want = (dense_diag + dense_off) @ flat
        assert np.allclose(np.transpose(got, (2, 1, 0)).reshape(n * b, 2), want)


def random_rotations(rng, n):
    q, r = np.linalg.qr(rng.standard_normal((n, 3, 3)))
    q *= np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    return q * np.sign(np.linalg.det(q))[:, None, None]


def connection_laplacian(rng, n, n_pairs, extra=0.3):
    """A weighted connection Laplacian of random rotations on a random graph, with some
    weight to a held outside added to the degrees (SPD, D^-1 A in (0, 2)), as a
    ComponentBlockMatrix and densely (n 3, n 3), row t * 3 + i."""
    k = rng.integers(0, n, n_pairs)
    l = (k + rng.integers(1, n, n_pairs)) % n
    keep = np.unique(np.minimum(k, l) * n + np.maximum(k, l), return_index=True)[1]
    k, l = k[keep], l[keep]
    w = rng.random(k.size) + 0.1
    rot = random_rotations(rng, k.size)
    degree = np.bincount(np.r_[k, l], np.r_[w, w], n) + extra * (rng.random(n) + 0.1)
    nbr, slot, row = BlockELLMatrix.slots(np.r_[k, l], np.r_[l, k], n)
    blocks = np.zeros((3, 3, nbr.shape[0], n))
    off = -w[:, None, None] * rot
    blocks[:, :, slot, row] = np.transpose(np.r_[off, np.swapaxes(off, 1, 2)], (1, 2, 0))
    dense = np.kron(np.diag(degree), np.eye(3))
    for a, b, block in zip(k, l, off):
        dense[3 * a:3 * a + 3, 3 * b:3 * b + 3] += block
        dense[3 * b:3 * b + 3, 3 * a:3 * a + 3] += block.T
    return ComponentBlockMatrix(degree, nbr, blocks), dense


def as_component(flat, m):
    """(n 3, m) dense vectors as ComponentBlockMatrix vectors (m, 3, n)."""
    return np.transpose(flat.reshape(-1, 3, m), (2, 1, 0))


def test_restricted_is_the_principal_submatrix():
    rng = np.random.default_rng(31)
    matrix, dense = connection_laplacian(rng, 30, 70)
    index = np.sort(rng.choice(30, 12, replace=False))
    sub = matrix.restricted(index)
    rows = (3 * index[:, None] + np.arange(3)).ravel()
    x = rng.standard_normal((2, 3, index.size))
    flat = np.transpose(x, (2, 1, 0)).reshape(-1, 2)
    assert np.allclose(sub.matvec(x), as_component(dense[np.ix_(rows, rows)] @ flat, 2))


def test_chebyshev_solve_is_symmetric_definite_and_within_its_bound():
    """The map r -> z, measured column by column, is symmetric and positive definite, and
    its error in the A-norm is within the Chebyshev bound of the interval holding the
    spectrum of D^-1 A (computed densely), against a direct solve."""
    rng = np.random.default_rng(32)
    matrix, dense = connection_laplacian(rng, 25, 60)
    d = np.repeat(matrix.diag, 3)
    spectrum = np.linalg.eigvalsh(dense / np.sqrt(d[:, None] * d[None, :]))
    lower, upper = spectrum[0], spectrum[-1]
    assert 0 < lower and upper < 2
    steps = 12
    solve = ChebyshevSolve(matrix, steps, lower, 2.0)
    n3 = dense.shape[0]
    columns = np.transpose(solve(as_component(np.eye(n3), n3)), (2, 1, 0)).reshape(n3, n3)
    assert np.allclose(columns, columns.T, atol=1e-12)
    assert np.linalg.eigvalsh(0.5 * (columns + columns.T))[0] > 0
    r = rng.standard_normal((n3, 2))
    exact = np.linalg.solve(dense, r)
    got = np.transpose(solve(as_component(r, 2)), (2, 1, 0)).reshape(n3, 2)
    kappa = 2.0 / lower
    bound = 2.0 * ((np.sqrt(kappa) - 1.0) / (np.sqrt(kappa) + 1.0)) ** steps
    for j in range(2):
        err = got[:, j] - exact[:, j]
        assert np.sqrt(err @ dense @ err) <= bound * np.sqrt(exact[:, j] @ dense @ exact[:, j])
    # more steps, closer
    many = ChebyshevSolve(matrix, 60, lower, 2.0)
    got = np.transpose(many(as_component(r, 2)), (2, 1, 0)).reshape(n3, 2)
    assert np.allclose(got, exact, rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="lower"):
        ChebyshevSolve(matrix, 4, 0.0)


def test_pcg_right_hand_sides_first_axis():
    """rhs_first: the same solves with the right-hand sides on the first axis."""
    rng = np.random.default_rng(15)
    dense = spd(rng, 24)
    b = rng.standard_normal((3, 24))
    b[1] *= 1e-6
    diag = np.diag(dense)
    x, info = pcg(lambda v: v @ dense.T, b, precond=lambda r: r / diag, tol=1e-12,
                  rhs_first=True)
    assert info.converged and np.all(info.residual <= 1e-12)
    assert np.allclose(x, np.linalg.solve(dense, b.T).T, rtol=1e-8, atol=1e-14)


def spd(rng, n):
    q = rng.standard_normal((n, n))
    return q @ q.T + n * np.eye(n)


def test_pcg_several_rhs_against_dense_solve():
    rng = np.random.default_rng(5)
    dense = spd(rng, 30)
    b = rng.standard_normal((30, 3))
    b[:, 2] *= 1e-6  # columns of very different sizes converge independently
    for precond in (None, jacobi(np.diag(dense))):
        x, info = pcg(lambda v: dense @ v, b, precond=precond, tol=1e-12)
        assert info.converged and info.iterations <= 60
        assert np.allclose(x, np.linalg.solve(dense, b), rtol=1e-8, atol=1e-14)
        assert np.all(info.residual <= 1e-12)


def test_pcg_warm_start_exact_takes_no_iteration():
    rng = np.random.default_rng(6)
    dense = spd(rng, 20)
    x_true = rng.standard_normal((20, 2))
    x, info = pcg(lambda v: dense @ v, dense @ x_true, x0=x_true, tol=1e-10)
    assert info.iterations == 0 and info.converged
    assert np.array_equal(x, x_true)


def test_pcg_reports_non_convergence():
    rng = np.random.default_rng(7)
    dense = spd(rng, 50)
    _, info = pcg(lambda v: dense @ v, rng.standard_normal((50, 1)), tol=1e-14, maxiter=2)
    assert info.iterations == 2 and not info.converged
    with pytest.raises(ValueError, match="warm start shape"):
        pcg(lambda v: dense @ v, np.ones((50, 1)), x0=np.ones((50, 2)))


def test_block_jacobi_inverts_the_diagonal_blocks():
    rng = np.random.default_rng(8)
    blocks = np.stack([spd(rng, 3) for _ in range(5)])
    r = rng.standard_normal((5, 3, 2))
    z = block_jacobi(blocks)(r)
    assert np.allclose(np.matmul(blocks, z), r)
    with pytest.raises(ValueError, match="positive"):
        jacobi(np.array([1.0, 0.0]))


def test_amg_preconditioner_converges_fast_and_scales():
    """PCG iterations with the multigrid barely grow with size; Jacobi's grow like the width."""
    rng = np.random.default_rng(9)
    iterations = {}
    for k in (20, 60):
        lap = grid_laplacian(k)
        b = rng.standard_normal((k * k, 3))
        b[0] = 0.0
        amg = AggregationAMG(lap, coarse_size=50)
        assert amg.n_levels >= 2
        x, info = pcg(lap.matvec, b, precond=amg, tol=1e-10)
        _, info_j = pcg(lap.matvec, b, precond=jacobi(lap.diagonal()), tol=1e-10, maxiter=5000)
        assert info.converged and info_j.converged
        assert np.allclose(lap.matvec(x), b, atol=1e-8 * np.abs(b).max() * k)
        iterations[k] = (info.iterations, info_j.iterations)
    assert iterations[60][0] <= 1.5 * iterations[20][0] + 3
    assert iterations[60][0] * 4 < iterations[60][1]


def test_amg_matches_dense_solution():
    lap = grid_laplacian(15)
    b = np.random.default_rng(10).standard_normal(225)
    b[0] = 0.0
    x, info = pcg(lap.matvec, b[:, None], precond=AggregationAMG(lap, coarse_size=20), tol=1e-12)
    assert info.converged
    assert np.allclose(x[:, 0], np.linalg.solve(lap.toarray(), b), atol=1e-8)


def test_amg_on_many_components_uses_no_dense_coarse_solve():
    """3000 separate 3 x 3 grids: coarsening stalls at one aggregate per grid."""
    one = grid_laplacian(3, fixed=(0,)).toarray()
    rows, cols = np.nonzero(one)
    k = 3000
    off = (9 * np.arange(k))[:, None]
    lap = CSRMatrix.from_coo((rows[None] + off).ravel(), (cols[None] + off).ravel(),
                             np.tile(one[rows, cols], k), (9 * k, 9 * k))
    amg = AggregationAMG(lap)
    assert amg.coarse_inverse is None
    b = np.random.default_rng(11).standard_normal((9 * k, 2))
    b[::9] = 0.0
    x, info = pcg(lap.matvec, b, precond=amg, tol=1e-10)
    assert info.converged and info.iterations < 40
    ref = np.linalg.solve(one, b[:9])
    assert np.allclose(x[:9], ref, atol=1e-8)


def test_spmatmul_in_row_blocks_equals_one_block(monkeypatch):
    from addon.core import sparse as sp

    rng = np.random.default_rng(5)
    def random_csr(n, m, density):
        mask = rng.random((n, m)) < density
        r, c = np.nonzero(mask)
        return CSRMatrix.from_coo(r, c, rng.standard_normal(r.size), (n, m))
    a, b = random_csr(60, 40, 0.2), random_csr(40, 50, 0.2)
    whole = spmatmul(a, b).toarray()
    monkeypatch.setattr(sp, "SPMATMUL_CHUNK", 37)  # many small blocks
    assert np.allclose(spmatmul(a, b).toarray(), whole)
    assert np.allclose(whole, a.toarray() @ b.toarray())


def test_symmetric_product_is_the_galerkin_product_and_symmetric(monkeypatch):
    """The upper-triangle Galerkin product R (A P) mirrored equals the dense P^T A P (with
    zero sums kept as entries where the full product has them), symmetric to the bit, also
    when the expansion runs in many row blocks."""
    from addon.core import sparse as sp

    rng = np.random.default_rng(12)
    lap = grid_laplacian(12)
    n = lap.shape[0]
    agg = rng.integers(0, 30, n)
    agg[:30] = np.arange(30)  # every aggregate used
    p = CSRMatrix.from_coo(np.r_[np.arange(n), rng.integers(0, n, 200)],
                           np.r_[agg, rng.integers(0, 30, 200)], rng.random(n + 200), (n, 30))
    r, ap = transpose(p), spmatmul(lap, p)
    full = spmatmul(r, ap)
    for chunk in (sp.SPMATMUL_CHUNK, 17):
        monkeypatch.setattr(sp, "SPMATMUL_CHUNK", chunk)
        sym = symmetric_product(r, ap)
        dense = sym.toarray()
        assert np.allclose(dense, p.toarray().T @ lap.toarray() @ p.toarray(), atol=1e-12)
        assert np.array_equal(dense, dense.T)
        assert np.array_equal(sym.indptr, full.indptr)
        assert np.array_equal(sym.indices, full.indices)


def test_coarsest_inverse_without_lapack_is_the_inverse():
    """The elementwise Gauss-Jordan inverse of the coarsest level equals LAPACK's on definite
    matrices (a multigrid's coarsest level among them) and declines semi-definite ones,
    which then take the pseudo-inverse."""
    from addon.core.sparse import _spd_inverse

    rng = np.random.default_rng(13)
    for n in (1, 3, 40, 150):
        m = rng.standard_normal((n, n))
        spd = m @ m.T + 1e-3 * n * np.eye(n)
        assert np.allclose(_spd_inverse(spd), np.linalg.inv(spd), rtol=1e-9,
                           atol=1e-9 * np.abs(np.linalg.inv(spd)).max())
    free = grid_laplacian(6, fixed=()).toarray()  # no Dirichlet row: singular
    assert _spd_inverse(free) is None
    lap = grid_laplacian(40)
    amg = AggregationAMG(lap, dtype=np.float64)
    coarse = lap
    for level in amg.levels:
        p = level[3]
        coarse = transpose(p).toarray() @ coarse.toarray() @ p.toarray()
        coarse = CSRMatrix.from_coo(*np.nonzero(coarse), coarse[np.nonzero(coarse)],
                                    coarse.shape)
    dense = coarse.toarray()
    assert dense.shape[0] == amg.coarse_n
    assert np.allclose(amg.coarse_inverse, np.linalg.inv(dense), rtol=1e-8,
                       atol=1e-8 * np.abs(np.linalg.inv(dense)).max())
    singular = AggregationAMG(grid_laplacian(12, fixed=()), dtype=np.float64)
    ref = np.linalg.pinv(singular_coarsest(singular, grid_laplacian(12, fixed=())))
    assert np.allclose(singular.coarse_inverse, ref, atol=1e-8 * np.abs(ref).max())


def singular_coarsest(amg, lap):
    coarse = lap.toarray()
    for level in amg.levels:
        p = level[3].toarray()
        coarse = p.T @ coarse @ p
    return coarse


def test_filter_weak_moves_weak_entries_onto_the_diagonal():
    """Against a dense computation: entries below theta sqrt(a_ii a_jj) leave their place and
    join the diagonal, so row sums and symmetry are kept."""
    rng = np.random.default_rng(21)
    n = 40
    rows, cols, vals = random_coo(rng, n, n, 300)
    dense = dense_of(rows, cols, vals, (n, n))
    dense = dense + dense.T
    np.fill_diagonal(dense, np.abs(dense).sum(axis=1) + 1.0)
    a = CSRMatrix.from_coo(*np.nonzero(dense), dense[np.nonzero(dense)], (n, n))
    theta = 0.1
    d = np.diag(dense)
    weak = (np.abs(dense) < theta * np.sqrt(np.outer(d, d))) & ~np.eye(n, dtype=bool) & (dense != 0)
    assert weak.sum() > 10 and (~weak & (dense != 0) & ~np.eye(n, dtype=bool)).sum() > 10
    expected = np.where(weak, 0.0, dense)
    expected[np.diag_indices(n)] += np.where(weak, dense, 0.0).sum(axis=1)
    filtered = filter_weak(a, theta)
    assert np.allclose(filtered.toarray(), expected)
    assert np.allclose(filtered.toarray().sum(axis=1), dense.sum(axis=1))
    assert filtered.nnz == np.count_nonzero(dense) - weak.sum()
    assert filter_weak(a, 1e-12) is a


def test_amg_filtered_prolongator_keeps_galerkin_coarse_operators():
    """The first level's prolongator is (I - omega D^-1 A_F) P0 with A_F the filtered matrix
    (dense check), every coarse operator is R A P of the full matrix (so SPD), the
    prolongator is sparser than the unfiltered one, and PCG still solves to the dense
    solution."""
    k = 30
    idx = np.arange(k * k).reshape(k, k)
    e = np.r_[np.c_[idx[:, :-1].ravel(), idx[:, 1:].ravel()],
              np.c_[idx[:-1].ravel(), idx[1:].ravel()],
              np.c_[idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()]]
    w = np.random.default_rng(22).uniform(0.01, 5.0, len(e))  # uneven: some edges are weak
    lap = CSRMatrix.from_coo(np.r_[e[:, 0], e[:, 1], e[:, 0], e[:, 1]],
                             np.r_[e[:, 1], e[:, 0], e[:, 0], e[:, 1]],
                             np.r_[-w, -w, w, w], (k * k, k * k)).with_fixed([0])
    dense = lap.toarray()
    amg = AggregationAMG(lap, coarse_size=20, dtype=np.float64, prolongator_filter=0.2)
    plain = AggregationAMG(lap, coarse_size=20, dtype=np.float64, prolongator_filter=0.0)
    a0, dinv, omega, p, r = amg.levels[0]
    p_dense = p.toarray()
    agg, n_agg = AggregationAMG._aggregates(lap, 0, by_pattern=False)
    assert n_agg == p.shape[1]  # the first matching coarsened enough: no fallback by pattern
    p0 = np.zeros_like(p_dense)
    p0[np.arange(dense.shape[0]), agg] = 1.0
    filtered = filter_weak(lap, 0.2).toarray()
    assert not np.allclose(filtered, dense)
    assert np.allclose(p_dense, p0 - omega * dinv[:, None] * (filtered @ p0))
    fine = dense
    for level in range(len(amg.levels)):
        a_l, _, _, p_l, r_l = amg.levels[level]
        assert np.allclose(a_l.toarray(), fine)
        assert np.allclose(r_l.toarray(), p_l.toarray().T)
        fine = p_l.toarray().T @ fine @ p_l.toarray()
        assert np.linalg.eigvalsh(fine).min() > 0
    assert amg.levels[0][3].nnz < plain.levels[0][3].nnz
    b = np.random.default_rng(23).standard_normal(dense.shape[0])
    b[0] = 0.0
    x, info = pcg(lap.matvec, b[:, None], precond=amg, tol=1e-12)
    assert info.converged
    assert np.allclose(x[:, 0], np.linalg.solve(dense, b), atol=1e-8)


def test_multigrid_on_a_graded_mesh_aggregates_by_relative_strength():
    """A disc meshed in rings whose size grows geometrically (isotropic triangles over three
    decades of size, edge weights 1 / l^2 over six): strength relative to both nodes' scale
    pairs small and large elements alike, so the V-cycle keeps its convergence rate (raw
    |a_ij| let the small rings' edges take every matching: 27 PCG iterations here)."""
    n_around, rings = 48, 60
    ratio = 1.0 + 2.0 * np.pi / n_around  # ring spacing ~ arc length: isotropic triangles
    radius = ratio ** np.arange(rings)
    angle = 2.0 * np.pi * np.arange(n_around) / n_around
    pts = np.stack([np.outer(radius, np.cos(angle)), np.outer(radius, np.sin(angle))], -1)
    pts = pts.reshape(-1, 2)
    idx = np.arange(rings * n_around).reshape(rings, n_around)
    nxt = np.roll(idx, -1, axis=1)
    e = np.r_[np.c_[idx.ravel(), nxt.ravel()], np.c_[idx[:-1].ravel(), idx[1:].ravel()],
              np.c_[idx[:-1].ravel(), nxt[1:].ravel()]]
    length = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1)
    w = (np.median(length) / length) ** 2
    assert w.max() / w.min() > 1e6
    n = rings * n_around
    lap = CSRMatrix.from_coo(np.r_[e[:, 0], e[:, 1], e[:, 0], e[:, 1]],
                             np.r_[e[:, 1], e[:, 0], e[:, 0], e[:, 1]],
                             np.r_[-w, -w, w, w], (n, n)).with_fixed([0])
    b = np.random.default_rng(31).standard_normal(n)
    b[0] = 0.0
    amg = AggregationAMG(lap, coarse_size=20, dtype=np.float64)
    x, info = pcg(lap.matvec, b[:, None], precond=amg, tol=1e-8, maxiter=200)
    dense = np.linalg.solve(lap.toarray(), b)
    assert np.abs(x[:, 0] - dense).max() < 1e-5 * np.abs(dense).max()
    assert info.iterations <= 18, info.iterations


def graded_grid_laplacian(k, growth):
    """A k x k triangulated grid whose spacing grows by ``growth`` per row and column (edge
    weights 1 / l^2 changing smoothly across it), one Dirichlet row."""
    steps = growth ** np.arange(k)
    xs, ys = np.meshgrid(np.cumsum(steps), 1.3 * np.cumsum(steps))
    pts = np.c_[xs.ravel(), ys.ravel()]
    idx = np.arange(k * k).reshape(k, k)
    e = np.r_[np.c_[idx[:, :-1].ravel(), idx[:, 1:].ravel()],
              np.c_[idx[:-1].ravel(), idx[1:].ravel()],
              np.c_[idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()]]
    w = 1.0 / np.sum((pts[e[:, 0]] - pts[e[:, 1]]) ** 2, axis=1)
    return CSRMatrix.from_coo(np.r_[e[:, 0], e[:, 1], e[:, 0], e[:, 1]],
                              np.r_[e[:, 1], e[:, 0], e[:, 0], e[:, 1]],
                              np.r_[-w, -w, w, w], (k * k, k * k)).with_fixed([0])


def test_multigrid_coarsens_evenly_where_the_strengths_change_smoothly():
    """Edge weights graded smoothly (1 % per row): every node's strongest connection lies
    uphill, so mutual strongest neighbours are rare and the matching by strength stalls. The
    level must still coarsen by about 4, not by the graph's shape alone into aggregates of
    a dozen, and the V-cycle must converge about as on the same grid spaced evenly."""
    k = 60
    b = np.random.default_rng(41).standard_normal(k * k)
    b[0] = 0.0
    iterations = {}
    for growth in (1.0, 1.01):
        lap = graded_grid_laplacian(k, growth)
        amg = AggregationAMG(lap, coarse_size=20, dtype=np.float64)
        x, info = pcg(lap.matvec, b[:, None], precond=amg, tol=1e-8, maxiter=200)
        dense = np.linalg.solve(lap.toarray(), b)
        assert np.abs(x[:, 0] - dense).max() < 1e-5 * np.abs(dense).max()
        coarsening = k * k / amg.levels[0][3].shape[1]
        assert 3.0 <= coarsening <= 7.0, (growth, coarsening)
        iterations[growth] = info.iterations
    assert iterations[1.01] <= 1.5 * iterations[1.0] + 2, iterations


def weighted_grid_laplacian(k, weights):
    idx = np.arange(k * k).reshape(k, k)
    e = np.r_[np.c_[idx[:, :-1].ravel(), idx[:, 1:].ravel()],
              np.c_[idx[:-1].ravel(), idx[1:].ravel()],
              np.c_[idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()]]
    w = weights(len(e))
    return CSRMatrix.from_coo(np.r_[e[:, 0], e[:, 1], e[:, 0], e[:, 1]],
                              np.r_[e[:, 1], e[:, 0], e[:, 0], e[:, 1]],
                              np.r_[-w, -w, w, w], (k * k, k * k)).with_fixed([0])


def test_multigrid_with_another_matrix_keeps_the_prolongators_and_is_galerkin():
    """``with_matrix``: the lent multigrid's prolongators (the same objects), every level's
    operator the Galerkin product R A P of the new matrix (dense check, SPD), the Jacobi
    steps from the new matrix's own diagonal and spectrum, the coarsest solve its
    pseudo-inverse; PCG
    with it reaches the dense solution of the new matrix, and in no more iterations than
    with the lent multigrid, whose weights differ by up to a factor 1e4."""
    k = 30
    rng = np.random.default_rng(31)
    lent_matrix = weighted_grid_laplacian(k, np.ones)
    other = weighted_grid_laplacian(k, lambda m: 10.0 ** rng.uniform(-2.0, 2.0, m))
    lent = AggregationAMG(lent_matrix, coarse_size=20, dtype=np.float64)
    amg = lent.with_matrix(other)
    assert len(amg.levels) == len(lent.levels) >= 2
    fine = other.toarray()
    for (a_l, dinv, _, p_l, r_l), lent_level in zip(amg.levels, lent.levels):
        assert p_l is lent_level[3] and r_l is lent_level[4]
        assert np.allclose(a_l.toarray(), fine, rtol=1e-12, atol=1e-12 * np.abs(fine).max())
        assert np.allclose(dinv, 1.0 / np.diag(fine))
        fine = p_l.toarray().T @ fine @ p_l.toarray()
        assert np.linalg.eigvalsh(fine).min() > 0
    assert np.allclose(amg.coarse_inverse, np.linalg.pinv(fine), atol=1e-10)
    # the finest level's damping: the new matrix's spectral estimate, as its own multigrid's
    own = AggregationAMG(other, coarse_size=20, dtype=np.float64)
    assert amg.levels[0][2] == own.levels[0][2] != lent.levels[0][2]
    b = rng.standard_normal(k * k)
    b[0] = 0.0
    x, info = pcg(other.matvec, b[:, None], precond=amg, tol=1e-12)
    _, lent_info = pcg(other.matvec, b[:, None], precond=lent, tol=1e-12, maxiter=2000)
    assert info.converged
    assert np.allclose(x[:, 0], np.linalg.solve(other.toarray(), b), atol=1e-8)
    assert info.iterations <= lent_info.iterations
    with pytest.raises(ValueError, match="with_matrix"):
        lent.with_matrix(weighted_grid_laplacian(k - 1, np.ones))
