"""Sparse symmetric systems in numpy: CSR and block-ELL matrices, preconditioned CG.

Blender ships numpy but not scipy, so the mesh closure (``mesh_closure``) solves its
least-squares problems here. Everything works on several right-hand sides at once: a vector
is an array whose *last* axis indexes the right-hand sides (``(n, m)`` for a scalar matrix,
``(n, b, m)`` for a matrix of ``b x b`` blocks), and CG runs one independent recurrence per
right-hand side, vectorized.

- ``CSRMatrix``: scalar entries, built from COO triplets (duplicates are summed);
  ``AnchoredPattern`` keeps the sparsity of one with fixed rows (``with_fixed``) for other
  values on the same graph.
- ``BlockELLMatrix``: ``b x b`` blocks, each row a diagonal block plus a few off-diagonal
  slots (ELLPACK layout: a triangle has at most a few neighbours, so padding is cheap and the
  product is a handful of batched matmuls, no scatter).
- ``pcg``: preconditioned conjugate gradients with warm start, tolerance and an iteration
  report; preconditioners: ``jacobi``, ``block_jacobi`` and ``AggregationAMG`` (a smoothed
  algebraic multigrid V-cycle by pairwise aggregation, for graph Laplacians).
"""

from dataclasses import dataclass, field

import numpy as np

from .frames import long_dot
from .graph import stable_order


def _coo_sum_duplicates(rows, cols, vals, n_cols):
    """Sort COO triplets by (row, col) and sum duplicates; vals may carry trailing axes."""
    rows = np.asarray(rows, dtype=np.int64).ravel()
    cols = np.asarray(cols, dtype=np.int64).ravel()
    vals = np.asarray(vals, dtype=np.float64)
    key = rows * n_cols + cols
    # stable: duplicates keep their order, so the rounding of their sums is fixed
    order, key = stable_order(key)
    vals = vals[order]
    if key.size == 0:
        return rows[:0], cols[:0], vals
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    summed = np.add.reduceat(vals, start, axis=0)
    return key[start] // n_cols, key[start] % n_cols, summed


#: A multigrid level that coarsens by less than this factor is aggregated again with the
#: strengths perturbed by ``GRADIENT_JITTER``, and if that coarsens too little as well, by
#: the graph's shape alone.
MIN_COARSENING = 3.0
#: Relative random perturbation of the connection strengths that only breaks ties in the
#: pairwise matching.
TIE_JITTER = 1e-3
#: Relative random perturbation of the strengths when the matching stalls. Mutual strongest
#: neighbours are rare where the strengths change smoothly across the mesh (a bent
#: cylinder's edge weights: every node's strongest connection lies uphill), so most nodes
#: stay unmatched; letting connections within about 1.4x of each other compete restores
#: the usual coarsening by 4-5, where the graph's shape alone (the next fallback) made
#: aggregates of 12 that interpolate poorly (1e5-vertex cylinder positions: 16 PCG
#: iterations, 8 with this).
GRADIENT_JITTER = 0.2


class CSRMatrix:
    """A scalar sparse matrix in compressed sparse row form.

    Attributes: ``indptr`` (n_rows + 1,), ``indices`` (nnz,), ``data`` (nnz,), ``shape``.
    A matrix kept for its products (``compact``) holds its entries in the padded layout
    alone and rebuilds ``indices`` and ``data`` from it when they are asked for.
    """

    def __init__(self, indptr, indices, data, shape):
        self.indptr = np.asarray(indptr, dtype=np.int64)
        self._indices = np.asarray(indices, dtype=np.int64)
        self._data = np.asarray(data, dtype=np.float64)
        self.shape = (int(shape[0]), int(shape[1]))
        if self.indptr.shape != (self.shape[0] + 1,) or self._indices.shape != self._data.shape:
            raise ValueError("CSRMatrix: inconsistent indptr / indices / data sizes")

    @property
    def indices(self):
        """Column of every stored entry (nnz,) int64, row after row."""
        return self._indices if self._indices is not None else self._entries_from_ell()[0]

    @property
    def data(self):
        """Value of every stored entry (nnz,), in the order of ``indices``."""
        return self._data if self._data is not None else self._entries_from_ell()[1]

    @property
    def dtype(self):
        """The float type of the entries (known without rebuilding a compacted matrix's)."""
        return (self._data if self._data is not None else self._ell_cache[1]).dtype

    def compact(self):
        """Keep the entries in the padded layout of the products alone, from the first
        product on (or now, if one was made): a multigrid's levels and a solve's operators
        are only multiplied by, and held both ways they held their entries twice (the CSR
        arrays and the padded slots: about 30 % of a mesh closure's memory). ``indices``
        and ``data`` are then rebuilt from the slots, to the bit, whenever asked for
        (set-up work: transposes, Galerkin products, ``to_coo``; never a product). A matrix
        whose products do not pad (``_build_ell`` chose reduceat) keeps its arrays.
        Returns the matrix."""
        self._products_only = True
        if hasattr(self, "_ell_cache"):
            self._drop_entries()
        return self

    def _drop_entries(self):
        if self._ell_cache is not None:
            self._indices = self._data = None

    def _entries_from_ell(self):
        """(indices int64, data) of a compacted matrix, from its padded layout: row r's
        entry j sits in slot j - indptr[r], or past the slots in the overflow, in order."""
        cols, vals, rest = self._ell_cache
        counts = np.diff(self.indptr)
        slot = np.arange(self.nnz) - np.repeat(self.indptr[:-1], counts)
        padded = slot < cols.shape[0]
        rows = self._row_of[padded]
        indices = np.empty(self.nnz, dtype=np.int64)
        data = np.empty(self.nnz, dtype=vals.dtype)
        indices[padded] = cols[slot[padded], rows]
        data[padded] = vals[slot[padded], rows]
        if rest is not None:
            indices[~padded], data[~padded] = rest[2], rest[3]
        return indices, data

    @property
    def _nonempty(self):
        """Rows with any stored entry, for the products through np.add.reduceat; found when
        first needed: the padded (ELL) products never need them, and 8 bytes a row of every
        multigrid level add up."""
        if not hasattr(self, "_nonempty_cache"):
            self._nonempty_cache = np.flatnonzero(np.diff(self.indptr) > 0)
        return self._nonempty_cache

    @property
    def _row_of(self):
        """Row index of every stored entry (nnz,). Computed on demand, not kept: the
        products need only indptr, and 8 bytes per entry of every multigrid level add up."""
        return np.repeat(np.arange(self.shape[0]), np.diff(self.indptr))

    @classmethod
    def from_coo(cls, rows, cols, vals, shape):
        """Build from triplets ``(rows[i], cols[i], vals[i])``; duplicate entries are summed.

        Raises ValueError when an index is outside ``shape``.
        """
        n_rows, n_cols = int(shape[0]), int(shape[1])
        rows = np.asarray(rows, dtype=np.int64).ravel()
        cols = np.asarray(cols, dtype=np.int64).ravel()
        vals = np.broadcast_to(np.asarray(vals, dtype=np.float64), rows.shape)
        if rows.size and (rows.min() < 0 or rows.max() >= n_rows
                          or cols.min() < 0 or cols.max() >= n_cols):
            raise ValueError(f"CSRMatrix.from_coo: index outside the shape {shape}")
        return cls._from_sorted(*_coo_sum_duplicates(rows, cols, vals, n_cols), (n_rows, n_cols))

    @classmethod
    def edge_laplacian(cls, a, b, weight, n):
        """The weighted graph Laplacian (n, n) of edges (a[i], b[i]) with weights weight[i]:
        ``-w`` off the diagonal (repeated edges summed), the weighted degree on it; nodes on
        no edge have no entry. As ``from_coo`` of the four triplet blocks (a, b, -w),
        (b, a, -w), (a, a, w), (b, b, w), but only the off-diagonal half is sorted: the
        degrees are one bincount, put in at each row's place among its sorted entries."""
        a = np.asarray(a, dtype=np.int64).ravel()
        b = np.asarray(b, dtype=np.int64).ravel()
        weight = np.asarray(weight, dtype=np.float64).ravel()
        ends = np.r_[a, b]
        if ends.size and (ends.min() < 0 or ends.max() >= n):
            raise ValueError(f"CSRMatrix.edge_laplacian: an edge end outside 0..{n - 1}")
        rows, cols, vals = _coo_sum_duplicates(ends, np.r_[b, a], -np.r_[weight, weight], n)
        degree = np.bincount(ends, weights=np.r_[weight, weight], minlength=n)
        nodes = np.flatnonzero(np.bincount(ends, minlength=n) > 0)
        # each degree goes before the first entry of its row right of the diagonal
        at = np.searchsorted(rows * n + cols, nodes * (n + 1))
        return cls._from_sorted(np.insert(rows, at, nodes), np.insert(cols, at, nodes),
                                np.insert(vals, at, degree[nodes]), (n, n))

    @classmethod
    def _from_sorted(cls, rows, cols, vals, shape):
        """Build from triplets already sorted by (row, col) without duplicates."""
        indptr = np.zeros(int(shape[0]) + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=int(shape[0])), out=indptr[1:])
        return cls(indptr, cols, vals, shape)

    @property
    def nnz(self):
        return int(self.indptr[-1])

    #: The padded (ELL) product holds at most this many slots a row: a few gathers and
    #: multiply-adds per slot, 2-4x faster than np.add.reduceat on the same entries.
    ELL_MAX_ROW = 32
    #: Cost of an entry left to np.add.reduceat (the entries of rows longer than the slots)
    #: against a padded slot's: the slot count minimises slots plus this times the overflow.
    ELL_OVERFLOW_COST = 4.0

    def _ell(self):
        """The padded layout, (cols (S, n_rows), vals (S, n_rows), overflow) or None: each
        row's first S entries in slots (padding: column 0, value 0), the entries past them
        in ``overflow`` = (rows with any, their starts in the overflow arrays, columns,
        values) or None. S is chosen per matrix: a few long rows (high-valence vertices,
        the coarse levels of a multigrid) overflow instead of padding every row to them."""
        if not hasattr(self, "_ell_cache"):
            self._ell_cache = self._build_ell()
            if getattr(self, "_products_only", False):
                self._drop_entries()
        return self._ell_cache

    def _build_ell(self):
        counts = np.diff(self.indptr)
        n_rows = self.shape[0]
        if self.nnz == 0:
            return None
        # entries past s slots, for every s up to the cap, from the histogram of row lengths
        lengths = np.arange(int(counts.max()) + 1)
        histogram = np.bincount(counts)
        slots = np.arange(1, min(int(counts.max()), self.ELL_MAX_ROW) + 1)
        overflow = (histogram * np.maximum(lengths[None, :] - slots[:, None], 0)).sum(axis=1)
        cost = slots * n_rows + self.ELL_OVERFLOW_COST * overflow
        best = int(np.argmin(cost))
        if cost[best] >= self.ELL_OVERFLOW_COST * self.nnz:
            return None  # all through reduceat
        n_slots = int(slots[best])
        slot = np.arange(self.nnz) - np.repeat(self.indptr[:-1], counts)
        row_of = self._row_of
        padded = slot < n_slots
        # a preconditioner's float32 matrices (a multigrid's levels, whose padded layouts are
        # its largest arrays) keep their slots' columns in int32 too: 4 bytes less a slot
        # keep the closure within its memory bound, for about 10 % more time in their
        # gathers (np.take converts the indices); the solves' float64 operators keep intp
        small = self.data.dtype == np.float32 and self.shape[1] < 2 ** 31
        cols = np.zeros((n_slots, n_rows), dtype=np.int32 if small else np.intp)
        vals = np.zeros((n_slots, n_rows), dtype=self.data.dtype)
        cols[slot[padded], row_of[padded]] = self.indices[padded]
        vals[slot[padded], row_of[padded]] = self.data[padded]
        rest = None
        if overflow[best]:
            over = np.flatnonzero(~padded)  # in row order: each row's overflow is one run
            over_rows = row_of[over]
            start = np.flatnonzero(np.r_[True, over_rows[1:] != over_rows[:-1]])
            rest = (over_rows[start], start, self.indices[over], self.data[over])
        return cols, vals, rest

    def astype(self, dtype):
        """A copy with data of another float type (float32 for cheap preconditioners); the
        matrix itself when it already has that type (a multigrid's finest level then shares
        the caller's matrix and its caches)."""
        if np.dtype(dtype) == self.dtype:
            return self
        data = self.data
        out = CSRMatrix(self.indptr, self.indices, data, self.shape)
        out._data = data.astype(dtype)  # the constructor's entries are float64
        return out

    def matvec(self, x):
        """Return ``A @ x`` for x of shape (n_cols,) or (n_cols, m) (m right-hand sides)."""
        x = np.asarray(x, dtype=self.dtype)
        if x.ndim == 2:
            out = self.matvec_columns(np.ascontiguousarray(x.T))
            return np.ascontiguousarray(out.T)
        tail = (1,) * (x.ndim - 1)
        ell = self._ell()
        if ell is not None:
            cols, vals, rest = ell
            out = vals[0].reshape((-1,) + tail) * np.take(x, cols[0], axis=0)
            for s in range(1, cols.shape[0]):
                out += vals[s].reshape((-1,) + tail) * np.take(x, cols[s], axis=0)
            if rest is not None:
                rest_rows, rest_start, rest_cols, rest_vals = rest
                out[rest_rows] += np.add.reduceat(
                    rest_vals.reshape((-1,) + tail) * np.take(x, rest_cols, axis=0),
                    rest_start, axis=0)
            return out
        # np.take is several times faster than fancy indexing on multi-column arrays
        prod = self.data.reshape((-1,) + tail) * np.take(x, self.indices, axis=0)
        out = np.zeros((self.shape[0],) + x.shape[1:], dtype=prod.dtype)
        if self._nonempty.size:
            out[self._nonempty] = np.add.reduceat(prod, self.indptr[self._nonempty], axis=0)
        return out

    __matmul__ = matvec

    #: The padded products gather and sum this many rows at a time: the (m, S, chunk)
    #: gathered entries of a chunk stay in cache and add no memory worth counting, where the
    #: whole (m, S, n) would add a fifth to a large solve's peak.
    MATVEC_CHUNK = 4096

    def matvec_columns(self, xt):
        """Return ``(A @ xt.T).T`` for xt of shape (m, n_cols): the right-hand sides as
        contiguous rows (a multigrid cycle keeps its vectors in this layout throughout).
        Rows of the matrix are taken a chunk at a time: one gather of every slot's column of
        every right-hand side, one multiply-sum over the slots (einsum), instead of a gather
        and a multiply-add per slot and right-hand side (a third to a half less time on a
        multigrid's levels; most on the coarse ones, whose many slots and few rows made the
        per-call cost of numpy the bulk)."""
        xt = np.asarray(xt, dtype=self.dtype)
        m = xt.shape[0]
        ell = self._ell()
        if ell is None:
            prod = self.data * np.take(xt, self.indices, axis=1, mode="clip")
            out = np.zeros((m, self.shape[0]), dtype=prod.dtype)
            if self._nonempty.size:
                out[:, self._nonempty] = np.add.reduceat(prod, self.indptr[self._nonempty],
                                                         axis=1)
            return out
        cols, vals, rest = ell
        n_rows = self.shape[0]
        out = np.empty((m, n_rows), dtype=xt.dtype)
        for lo in range(0, n_rows, self.MATVEC_CHUNK):  # loop over chunks of rows
            hi = min(lo + self.MATVEC_CHUNK, n_rows)
            # the columns are the matrix's own, in range: "clip" skips the bounds check of
            # "raise", a quarter of a gather's time
            gathered = np.take(xt, cols[:, lo:hi], axis=1, mode="clip")  # (m, S, hi - lo)
            np.einsum("st,mst->mt", vals[:, lo:hi], gathered, out=out[:, lo:hi])
        if rest is not None:
            rest_rows, rest_start, rest_cols, rest_vals = rest
            out[:, rest_rows] += np.add.reduceat(
                rest_vals * np.take(xt, rest_cols, axis=1, mode="clip"), rest_start, axis=1)
        return out

    def diagonal(self):
        """The main diagonal, shape (min(shape),)."""
        diag = np.zeros(min(self.shape))
        row_of = self._row_of
        on_diag = self.indices == row_of
        diag[row_of[on_diag]] = self.data[on_diag]
        return diag

    def to_coo(self):
        """Return (rows, cols, data)."""
        return self._row_of.copy(), self.indices.copy(), self.data.copy()

    def toarray(self):
        """Dense copy (for tests and tiny coarse systems)."""
        dense = np.zeros(self.shape)
        np.add.at(dense, (self._row_of, self.indices), self.data)
        return dense

    def with_fixed(self, fixed):
        """Dirichlet elimination: rows and columns of ``fixed`` become those of the identity.

        Solve ``A' x = b'`` with ``b'[fixed] = value`` and ``b'[free] = b - A[:, fixed] value``
        (see ``fixed_rhs_correction``) to get the solution with ``x[fixed] = value``.
        """
        fixed_mask = np.zeros(self.shape[0], dtype=bool)
        fixed_mask[np.asarray(fixed, dtype=np.int64)] = True
        row_of = self._row_of
        keep = ~(fixed_mask[row_of] | fixed_mask[self.indices])
        fixed_idx = np.flatnonzero(fixed_mask)
        # the kept entries stay sorted; a fixed row has none left, so its identity entry
        # goes where the kept entries of the rows after it begin (no sort)
        rows, cols, vals = row_of[keep], self.indices[keep], self.data[keep]
        at = np.searchsorted(rows, fixed_idx)
        return CSRMatrix._from_sorted(np.insert(rows, at, fixed_idx),
                                      np.insert(cols, at, fixed_idx),
                                      np.insert(vals, at, 1.0), self.shape)


class AnchoredPattern:
    """The sparsity of ``CSRMatrix.from_coo(rows, cols, values, (n, n)).with_fixed(fixed)``,
    kept for matrices of one graph with other values: ``anchored(values)`` builds the same
    matrix, to the bit (duplicates summed in the same order), without sorting again."""

    def __init__(self, rows, cols, n, fixed):
        key = np.asarray(rows, dtype=np.int64) * n + np.asarray(cols, dtype=np.int64)
        self._order, key = stable_order(key)
        self._start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        rows, cols = key[self._start] // n, key[self._start] % n
        fixed_mask = np.zeros(n, dtype=bool)
        fixed_mask[np.asarray(fixed, dtype=np.int64)] = True
        self._keep = ~(fixed_mask[rows] | fixed_mask[cols])
        fixed_idx = np.flatnonzero(fixed_mask)
        key = np.r_[rows[self._keep], fixed_idx] * n + np.r_[cols[self._keep], fixed_idx]
        self._fixed_order, key = stable_order(key)
        self._fixed_start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        self._ones = np.ones(fixed_idx.size)
        key = key[self._fixed_start]
        self._indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(key // n, minlength=n), out=self._indptr[1:])
        self._indices = key % n
        self.n = n

    def anchored(self, values):
        """The anchored matrix (n, n) of COO ``values`` in the order of the pattern's entries."""
        data = np.add.reduceat(np.asarray(values, dtype=np.float64)[self._order], self._start)
        data = np.r_[data[self._keep], self._ones][self._fixed_order]
        return CSRMatrix(self._indptr, self._indices,
                         np.add.reduceat(data, self._fixed_start), (self.n, self.n))


@dataclass
class BlockELLMatrix:
    """A square matrix of ``b x b`` blocks: one diagonal block per row plus off-diagonal slots.

    ``diag`` (n, b, b), or (n,) for diagonal blocks that are multiples of the identity (a
    connection Laplacian's: then the product skips a batched matmul); ``neighbours`` (S, n)
    column indices of the off-diagonal slots (padding slots point at the row itself and hold
    zero blocks); ``blocks`` (S, n, b, b).
    """

    diag: np.ndarray
    neighbours: np.ndarray
    blocks: np.ndarray = field(repr=False)

    @staticmethod
    def slots(rows, cols, n):
        """Slot layout of off-diagonal entries (rows[i], cols[i]): returns (neighbours, slot, row).

        ``slot[i]`` is the position of entry i in its row; build the block array as
        ``blocks = zeros((S, n, b, b)); blocks[slot, rows] = entry_blocks``.
        """
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        order = np.argsort(rows, kind="stable")
        counts = np.bincount(rows, minlength=n)
        starts = np.r_[0, np.cumsum(counts)[:-1]]
        slot = np.empty(rows.size, dtype=np.int64)
        slot[order] = np.arange(rows.size) - starts[rows[order]]
        n_slots = int(counts.max()) if rows.size else 0
        neighbours = np.tile(np.arange(n), (n_slots, 1))
        neighbours[slot, rows] = cols
        return neighbours, slot, rows

    @property
    def n(self):
        return self.diag.shape[0]

    def matvec(self, x):
        """Return ``A @ x`` for x of shape (n, b) or (n, b, m)."""
        x = np.asarray(x, dtype=np.float64)
        vec = x.ndim == 2
        if vec:
            x = x[..., None]
        if self.diag.ndim == 1:
            out = self.diag[:, None, None] * x
        else:
            out = np.matmul(self.diag, x)
        for s in range(self.neighbours.shape[0]):
            out += np.matmul(self.blocks[s], np.take(x, self.neighbours[s], axis=0))
        return out[..., 0] if vec else out

    __matmul__ = matvec


@dataclass
class ComponentBlockMatrix:
    """A ``BlockELLMatrix`` in component-major layout: the same matrix, its vectors stored
    (m, b, n) (right-hand side, block component, row) instead of (n, b, m).

    ``diag`` (n,) (diagonal blocks that are multiples of the identity) or (b, b, n);
    ``neighbours`` (S, n) as in ``BlockELLMatrix``; ``blocks`` (b, b, S, n): entry (i, j) of
    slot s of row r at ``blocks[i, j, s, r]``. Each slot's product is one 1-D gather of the
    m * b component rows and a multiply-add over them (einsum), about twice as fast in
    numpy as the batched b x b matmuls of the row-major layout. Use ``pcg(...,
    rhs_first=True)`` with it.
    """

    diag: np.ndarray
    neighbours: np.ndarray
    blocks: np.ndarray = field(repr=False)

    @property
    def n(self):
        return self.neighbours.shape[1]

    def astype(self, dtype):
        """The same matrix with entries of another float type (float32 for a cheap
        preconditioner); vectors must then have that type too."""
        return ComponentBlockMatrix(self.diag.astype(dtype), self.neighbours,
                                    self.blocks.astype(dtype))

    #: Rows per chunk of the product: a chunk's gathered neighbours, m b S rows of it, stay
    #: in cache.
    MATVEC_CHUNK = 8192

    def matvec(self, x):
        """Return ``A @ x`` for x of shape (m, b, n). A chunk of rows at a time: one gather of
        all its slots' neighbours, then a multiply-sum over the block columns per slot
        (einsum), added slot after slot. That is the rounding of a whole-length product per
        slot, bit for bit, in three quarters of its time; one einsum over slots and block
        columns together was a little faster but rounded otherwise, and the in-betweens of
        a sphere with collapsed poles (tests/core/test_mesh_keys_degenerate.py) then followed
        a rigid motion of the keys to 5e-9 of their size instead of 3e-10."""
        m, b, n = x.shape
        flat = x.reshape(m * b, n)
        if self.diag.ndim == 1:
            out = self.diag * x
        else:
            out = np.einsum("ijt,mjt->mit", self.diag, x)
        n_slots = self.neighbours.shape[0]
        for lo in range(0, n, self.MATVEC_CHUNK):  # loop over chunks of rows
            hi = min(lo + self.MATVEC_CHUNK, n)
            # neighbours in range (as CSRMatrix's columns): "clip" skips the bounds check
            gathered = np.take(flat, self.neighbours[:, lo:hi], axis=1, mode="clip").reshape(
                m, b, n_slots, hi - lo)
            chunk = out[:, :, lo:hi]
            for s in range(n_slots):  # loop over slots
                chunk += np.einsum("ijt,mjt->mit", self.blocks[:, :, s, lo:hi],
                                   gathered[:, :, s])
        return out

    __matmul__ = matvec

    def restricted(self, index):
        """The principal submatrix on the rows and columns ``index`` (k,), as a
        ``ComponentBlockMatrix`` of k rows: vectors (m, b, k) hold the entries at ``index``,
        and the entries of the other rows count as zero (a Dirichlet subproblem). The
        diagonal blocks are the full matrix's, couplings to rows outside ``index`` dropped."""
        index = np.asarray(index, dtype=np.int64)
        k = index.size
        local = np.full(self.n, -1, dtype=np.int64)
        local[index] = np.arange(k)
        neighbours = local[self.neighbours[:, index]]
        outside = neighbours < 0
        own = np.broadcast_to(np.arange(k), neighbours.shape)
        blocks = self.blocks[:, :, :, index]  # a copy (fancy index): zeroed where outside
        blocks[:, :, outside] = 0.0
        return ComponentBlockMatrix(self.diag[..., index], np.where(outside, own, neighbours),
                                    blocks)


class ChebyshevSolve:
    """A fixed number of Chebyshev steps for ``A z = r`` with Jacobi scaling, from z = 0:
    ``z = q(D^-1 A) D^-1 r`` for a fixed polynomial q, so the map r -> z is linear and
    symmetric, and positive definite while the spectrum of ``D^-1 A`` lies in (0, ``upper``]
    (a preconditioner's building block, unlike a few steps of CG, which depend on r).

    Error components of ``D^-1 A``-eigenvalues in [``lower``, ``upper``] shrink by about
    ``2 ((sqrt(kappa) - 1) / (sqrt(kappa) + 1))^steps``, kappa = upper / lower; those below
    ``lower`` shrink less but never grow. ``matrix``: a ``ComponentBlockMatrix`` whose
    diagonal blocks are multiples of the identity (``diag`` (n,)); vectors (m, b, n).
    """

    def __init__(self, matrix, steps, lower, upper=2.0):
        if matrix.diag.ndim != 1 or np.any(matrix.diag <= 0):
            raise ValueError("ChebyshevSolve: the matrix needs positive scalar diagonal blocks")
        if not 0.0 < lower < upper:
            raise ValueError(f"ChebyshevSolve: need 0 < lower < upper, got {lower}, {upper}")
        self.matrix, self.steps = matrix, int(steps)
        self.lower, self.upper = float(lower), float(upper)
        self.dinv = 1.0 / matrix.diag
        # The steps run with the vectors row-major, (n, b, m): a product is then one gather
        # of the neighbours' (b, m) blocks and one batched (b, S b) x (S b, m) matmul. A
        # patch of a few hundred rows costs numpy's per-call overhead above all, and this
        # takes half the calls of the component-major product.
        n_slots, b = matrix.neighbours.shape[0], matrix.blocks.shape[0]
        self._rows_blocks = np.ascontiguousarray(  # [t, i, s b + j] = blocks[i, j, s, t]
            np.transpose(matrix.blocks, (3, 0, 2, 1)).reshape(matrix.n, b, n_slots * b))
        self._rows_neighbours = np.ascontiguousarray(matrix.neighbours.T)  # (n, S)

    def _rows_matvec(self, x):
        """The matrix times x (n, b, m), row-major."""
        n, b, m = x.shape
        gathered = x[self._rows_neighbours].reshape(n, self._rows_blocks.shape[2], m)  # S b
        out = np.matmul(self._rows_blocks, gathered)
        out += self.matrix.diag[:, None, None] * x
        return out

    def __call__(self, r):
        centre, half_width = 0.5 * (self.upper + self.lower), 0.5 * (self.upper - self.lower)
        sigma = centre / half_width
        rho = 1.0 / sigma
        residual = np.array(np.transpose(r, (2, 1, 0)), dtype=np.float64)  # (n, b, m)
        dinv = self.dinv[:, None, None]
        step = dinv * residual / centre
        z = np.zeros_like(residual)
        for _ in range(self.steps):  # loop over Chebyshev steps (the three-term recurrence)
            z += step
            residual -= self._rows_matvec(step)
            rho_next = 1.0 / (2.0 * sigma - rho)
            step *= rho_next * rho
            step += (2.0 * rho_next / half_width) * (dinv * residual)
            rho = rho_next
        return np.ascontiguousarray(np.transpose(z, (2, 1, 0)))


@dataclass
class CGInfo:
    """What ``pcg`` did: iterations, relative residual per right-hand side, convergence."""

    iterations: int
    residual: np.ndarray
    converged: bool
    residual_norm: np.ndarray = None  # absolute ||r_j|| per right-hand side

    def as_dict(self):
        return {"iterations": self.iterations,
                "residual": float(np.max(self.residual, initial=0.0)),
                "converged": bool(self.converged)}


def _dot(a, b):
    """Per-right-hand-side dot products: sum over every axis but the last."""
    if a.ndim == 1:
        return long_dot(a, b)
    m = a.shape[-1]
    return np.einsum("ij,ij->j", a.reshape(-1, m), b.reshape(-1, m))


def _dot_first(a, b):
    """Per-right-hand-side dot products: sum over every axis but the first."""
    m = a.shape[0]
    return np.einsum("ij,ij->i", a.reshape(m, -1), b.reshape(m, -1))


def pcg(matvec, b, x0=None, precond=None, *, tol=1e-10, maxiter=1000, atol=0.0,
        rhs_first=False, overwrite_b=False):
    """Preconditioned conjugate gradients for SPD ``A x = b``, several right-hand sides at once.

    Parameters
    ----------
    matvec : callable x -> A x (x shaped like b).
    b : array (..., m); the last axis indexes the m right-hand sides (m = 1: add the axis);
        with ``rhs_first`` the first axis does, (m, ...) (``ComponentBlockMatrix`` vectors).
    x0 : warm start, shaped like b (zeros if None).
    precond : callable r -> M^-1 r (an SPD approximation of A^-1), or None.
    tol, atol : stop when ``||r_j|| <= max(tol * ||b_j||, atol)`` for every column j.
    maxiter : iteration cap (the returned info says whether it converged).
    overwrite_b : with a zero start, b (float64) becomes the residual's storage (one vector
        less at the memory peak of a large solve); b is then overwritten.

    Returns ``(x, CGInfo)``. Columns that converge stop updating (their step is zeroed).
    The updates run in place (no temporaries per step): the vectors of a frame solve are 48
    bytes per triangle each.
    """
    b = np.asarray(b, dtype=np.float64)
    x = np.zeros_like(b) if x0 is None else np.array(x0, dtype=np.float64)
    if x.shape != b.shape:
        raise ValueError(f"pcg: warm start shape {x.shape} differs from right-hand side {b.shape}")
    if precond is None:
        precond = lambda r: r  # noqa: E731
    # alpha and beta broadcast against the vectors: (m,) on the last axis or the first
    dot, tail = (_dot_first, (1,) * (b.ndim - 1)) if rhs_first else (_dot, ())
    b_norm = np.sqrt(dot(b, b))
    threshold = np.maximum(tol * b_norm, atol)
    if x0 is None:  # no product for a zero start
        r = b if overwrite_b else b.copy()
    else:
        r = b - matvec(x)
    r_norm = np.sqrt(dot(r, r))
    active = r_norm > threshold
    it = 0
    if np.any(active):
        z = precond(r)
        p = z.copy()  # z may be r itself (no preconditioner), which changes below
        rz = dot(r, z)
        while it < maxiter:
            it += 1
            ap = matvec(p)
            if np.may_share_memory(ap, p):  # a matvec that hands back its argument
                ap = ap.copy()
            pap = dot(p, ap)
            alpha = np.where(active & (pap > 0), rz / np.where(pap > 0, pap, 1.0), 0.0)
            alpha = alpha.reshape(alpha.shape + tail)
            ap *= alpha
            r -= ap
            x += np.multiply(alpha, p, out=ap)  # ap's storage is the scratch vector
            del ap
            r_norm = np.sqrt(dot(r, r))
            active &= r_norm > threshold
            if not np.any(active):
                break
            z = precond(r)
            rz_new = dot(r, z)
            beta = np.where(active, rz_new / np.where(rz != 0, rz, 1.0), 0.0)
            p *= beta.reshape(beta.shape + tail)  # p = z + beta p, the same roundings
            p += z
            del z
            rz = rz_new
    rel = r_norm / np.where(b_norm > 0, b_norm, 1.0)
    return x, CGInfo(it, rel, bool(np.all(r_norm <= threshold)), r_norm)


def jacobi(diagonal):
    """Jacobi preconditioner r -> r / diag (diag of shape (n,); r of shape (n, ...))."""
    d = np.asarray(diagonal, dtype=np.float64)
    if np.any(d <= 0):
        raise ValueError("jacobi: the diagonal must be positive (is the matrix SPD?)")
    inv = 1.0 / d

    def apply(r):
        return inv.reshape((-1,) + (1,) * (r.ndim - 1)) * r

    return apply


def block_jacobi(diag_blocks):
    """Block-Jacobi preconditioner: r_i -> D_i^-1 r_i, D_i the (b, b) diagonal blocks."""
    inv = np.linalg.inv(np.asarray(diag_blocks, dtype=np.float64))

    def apply(r):
        return np.matmul(inv, r) if r.ndim == 3 else np.matmul(inv, r[..., None])[..., 0]

    return apply


# --------------------------------------------------------------------------------------------
# Sparse products (for the multigrid hierarchy: P^T A P)


def transpose(a):
    """Transpose of a CSRMatrix."""
    rows, cols, vals = a.to_coo()
    return CSRMatrix.from_coo(cols, rows, vals, (a.shape[1], a.shape[0]))


#: spmatmul expands at most about this many products at once (a multigrid's coarse
#: Galerkin products expand to many times their result: 1.3 GB at 2e5 triangles in one go).
SPMATMUL_CHUNK = 1 << 22


def spmatmul(a, b, upper=False):
    """Sparse product ``a @ b`` of two CSRMatrix (vectorized row expansion, then COO sum),
    in blocks of a's rows so that the expansion's memory stays bounded. ``upper``: only the
    entries on and above the diagonal (``symmetric_product`` mirrors them), each b row's
    entries left of the a entry's row skipped before the expansion."""
    if a.shape[1] != b.shape[0]:
        raise ValueError(f"spmatmul: shapes {a.shape} and {b.shape} do not chain")
    a_row_of = a._row_of
    # the entries read once (a compacted matrix rebuilds them on every read)
    a_indices, a_data, b_indices, b_data = a.indices, a.data, b.indices, b.data
    # the b entries each a entry (i, k) meets: b's row k from its first column >= i (upper)
    # or all of it; b's rows are sorted, so that start is one search of the global keys
    b_first = b.indptr[:-1][a_indices]
    if upper:
        b_keys = b._row_of * b.shape[1] + b_indices
        b_first = np.searchsorted(b_keys, a_indices * b.shape[1] + a_row_of)
    reps_all = b.indptr[1:][a_indices] - b_first
    # expanded entries per row of a, and row blocks of about SPMATMUL_CHUNK of them
    per_row = np.bincount(a_row_of, weights=reps_all, minlength=a.shape[0]).astype(np.int64)
    bounds = np.searchsorted(np.cumsum(per_row), np.arange(1, 1 + int(per_row.sum())
                                                          // SPMATMUL_CHUNK) * SPMATMUL_CHUNK)
    starts = np.unique(np.r_[0, bounds, a.shape[0]])
    parts = []
    for lo, hi in zip(starts[:-1], starts[1:]):  # loop over row blocks (one for small products)
        e0, e1 = a.indptr[lo], a.indptr[hi]
        a_vals = a_data[e0:e1]
        a_rows = a_row_of[e0:e1]
        reps = reps_all[e0:e1]
        total = int(reps.sum())
        out_rows = np.repeat(a_rows, reps)
        # the global b index of every expanded entry: its run's first b entry, plus its
        # position inside that run (its position in the expansion less its run's start)
        b_index = np.repeat(b_first[e0:e1] - (np.cumsum(reps) - reps), reps)
        b_index += np.arange(total)
        out_vals = np.repeat(a_vals, reps) * b_data[b_index]
        parts.append(_coo_sum_duplicates(out_rows, b_indices[b_index], out_vals, b.shape[1]))
    rows = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0, np.int64)
    cols = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0, np.int64)
    vals = np.concatenate([p[2] for p in parts]) if parts else np.zeros(0)
    # the blocks are consecutive row ranges, each sorted and summed: so is their concatenation
    return CSRMatrix._from_sorted(rows, cols, vals, (a.shape[0], b.shape[1]))


def symmetric_product(a, b):
    """``a @ b`` for a product known to be symmetric (a multigrid's Galerkin product
    ``R (A P)`` with ``R = P^T``): only the upper triangle is expanded and summed (about half
    the expansion, which sets the cost of building a multigrid), the lower one is its mirror,
    so the result is symmetric to the bit."""
    upper = spmatmul(a, b, upper=True)
    rows, cols, vals = upper._row_of, upper.indices, upper.data
    strict = np.flatnonzero(cols > rows)
    # the mirrored entries (c, r) sorted by (c, r): stable by c, as r ascends already
    mirror = strict[np.argsort(cols[strict], kind="stable")]
    n = upper.shape[0]
    lower_count = np.bincount(cols[strict], minlength=n)
    upper_count = np.diff(upper.indptr)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(lower_count + upper_count, out=indptr[1:])
    # per row its mirrored entries (all left of the diagonal) first, then its own
    lower_at = (np.repeat(indptr[:-1], lower_count)
                + np.arange(mirror.size) - np.repeat(np.cumsum(lower_count) - lower_count,
                                                     lower_count))
    upper_at = (np.repeat(indptr[:-1] + lower_count - upper.indptr[:-1], upper_count)
                + np.arange(rows.size))
    indices = np.empty(indptr[-1], dtype=np.int64)
    data = np.empty(indptr[-1], dtype=upper.data.dtype)
    indices[lower_at], data[lower_at] = rows[mirror], vals[mirror]
    indices[upper_at], data[upper_at] = cols, vals
    return CSRMatrix(indptr, indices, data, upper.shape)


# --------------------------------------------------------------------------------------------
# Algebraic multigrid by pairwise aggregation (smoothed aggregation, V-cycle)


def _strongest(rows, cols, score, n):
    """For each node, its neighbour of largest score (-1 if none); rows sorted ascending."""
    choice = np.full(n, -1, dtype=np.int64)
    if rows.size == 0:
        return choice
    start = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
    best = np.maximum.reduceat(score, start)
    hit = score == np.repeat(best, np.diff(np.r_[start, rows.size]))
    idx = np.flatnonzero(hit)
    first = np.r_[True, rows[idx[1:]] != rows[idx[:-1]]]
    choice[rows[idx[first]]] = cols[idx[first]]
    return choice


def _pairwise_aggregates(a, rounds=3, seed=0, by_pattern=False, jitter=TIE_JITTER):
    """Aggregate the nodes of a's graph into pairs (a few triples and singletons).

    Rounds of mutual strongest-neighbour matching (vectorized, like Luby's algorithm), then
    unmatched nodes join the aggregate of their strongest neighbour. A connection's strength
    is ``|a_ij| / sqrt(a_ii a_jj)``: relative to both nodes' own scale, so that on a graded
    mesh (edge weights 1 / l^2 spanning five decades on a face) small and large elements
    pair up alike; raw ``|a_ij|`` let the small ones' strong edges take every matching and
    left the coarse levels poor (face positions: 74 PCG iterations against 27).
    ``by_pattern``: every connection counts as equally strong (the graph's shape decides,
    not the values). ``jitter``: the relative random perturbation of the strengths (a fixed
    seed): ``TIE_JITTER`` breaks ties only, ``GRADIENT_JITTER`` lets connections within
    about that factor of each other compete (see there). Returns (agg (n,), n_agg).
    """
    n = a.shape[0]
    rows, cols, vals = a.to_coo()  # CSR order: rows ascending
    on_diag = rows == cols
    diag = np.zeros(n)
    diag[rows[on_diag]] = np.abs(vals[on_diag])
    off = ~on_diag
    rows, cols = rows[off], cols[off]
    if by_pattern:
        strength = np.ones(rows.size)
    else:
        scale = np.sqrt(diag[rows] * diag[cols])
        strength = np.abs(vals[off]) / np.where(scale > 0, scale, 1.0)
    # a fixed random perturbation keeps the matching deterministic and well spread
    noise = np.random.default_rng(seed).random(n)
    score = strength * (1.0 + jitter * (noise[rows] + noise[cols]))
    partner = np.full(n, -1, dtype=np.int64)
    for _ in range(rounds):
        free = (partner[rows] < 0) & (partner[cols] < 0)
        if not np.any(free):
            break
        choice = _strongest(rows[free], cols[free], score[free], n)
        nodes = np.flatnonzero(choice >= 0)
        mutual = nodes[choice[choice[nodes]] == nodes]
        partner[mutual] = choice[mutual]
    agg = np.full(n, -1, dtype=np.int64)
    leaders = np.flatnonzero((partner >= 0) & (np.arange(n) < np.maximum(partner, 0)))
    agg[leaders] = np.arange(leaders.size)
    agg[partner[leaders]] = agg[leaders]
    n_agg = leaders.size
    # unmatched nodes join their strongest aggregated neighbour, else stay alone
    join = (agg[rows] < 0) & (agg[cols] >= 0)
    if np.any(join):
        choice = _strongest(rows[join], cols[join], score[join], n)
        lonely = np.flatnonzero(choice >= 0)
        agg[lonely] = agg[choice[lonely]]
    alone = np.flatnonzero(agg < 0)
    agg[alone] = n_agg + np.arange(alone.size)
    return agg, n_agg + alone.size


def _spectral_radius_dinv_a(a, dinv, iters=12, seed=1):
    """Power-iteration estimate of rho(D^-1 A) (slightly inflated, for safe damping); ``a``
    may be a float32 copy (the products round to 1e-7, far below the 5 % inflation)."""
    x = np.random.default_rng(seed).standard_normal(a.shape[0])
    rho = 1.0
    for _ in range(iters):
        y = dinv * a.matvec(x)
        y_norm = np.sqrt(long_dot(y, y))  # np.linalg.norm would wake BLAS threads
        rho = y_norm / max(np.sqrt(long_dot(x, x)), 1e-300)
        x = y / max(y_norm, 1e-300)
    return 1.05 * rho


#: Damped Jacobi steps on a coarsest level too large for a dense inverse.
COARSE_JACOBI_STEPS = 8
#: A coarsest level of at most this many nodes is inverted by ``_spd_inverse`` (elementwise
#: Gauss-Jordan steps) rather than LAPACK: numpy's pseudo-inverse and inverse wake
#: OpenBLAS's worker threads, which then spin for tens of milliseconds of CPU after every
#: call (40 to 50 ms per multigrid on a loaded machine, more on an idle one), for a 5 ms
#: inverse of the usual 60 to 200 nodes.
ELEMENTWISE_INVERSE_MAX = 256


def _spd_inverse(dense):
    """Inverse of a symmetric positive definite matrix (n, n) by Gauss-Jordan elimination
    on the diagonal pivots, in elementwise numpy (no BLAS: see ``ELEMENTWISE_INVERSE_MAX``),
    or None when a pivot is not clearly positive (semi-definite: the caller takes the
    pseudo-inverse). In place on a copy: after step k, row and column k hold those of the
    inverse of the leading block and the Schur complement fills the rest."""
    m = np.array(dense, dtype=np.float64)
    n = m.shape[0]
    floor = 1e-12 * max(float(np.abs(np.diagonal(m)).max()) if n else 0.0, 1e-300)
    for k in range(n):  # loop over pivots (a coarsest level: at most a few hundred)
        pivot = m[k, k]
        if not pivot > floor:
            return None
        row = m[k].copy()
        row[k] = -1.0
        col = row / pivot  # the pivot column, by symmetry the pivot row over the pivot
        m -= np.multiply.outer(col, row)
        m[k] = col
        m[:, k] = col
        m[k, k] = -1.0 / pivot
    return -m


#: The prolongator is smoothed with the level's matrix less its off-diagonal entries weaker
#: than this fraction of sqrt(a_ii a_jj) (see ``filter_weak``): smoothing with the full
#: matrix densifies the Galerkin products level by level (up to 140 entries a row on a bent
#: cylinder's dual graph), and the weak entries add width without helping interpolation.
#: The coarse operators stay the exact Galerkin products R A P, so they stay SPD. 0.15
#: already costs PCG iterations.
PROLONGATOR_FILTER = 0.05


def filter_weak(a, theta):
    """``a`` without its weak off-diagonal entries, ``|a_ij| < theta sqrt(a_ii a_jj)``, each
    added to its row's diagonal instead: row sums are kept (the smoothed prolongator then
    still interpolates constants exactly) and so is symmetry, as the test is symmetric in
    i and j. Not necessarily definite. Returns ``a`` itself when nothing is dropped."""
    rows, cols, vals = a._row_of, a.indices, a.data
    diag = a.diagonal()
    scale = np.sqrt(np.abs(diag[rows] * diag[cols]))
    weak = (rows != cols) & (np.abs(vals) < theta * scale)
    if not np.any(weak):
        return a
    lumped = np.bincount(rows[weak], weights=vals[weak], minlength=a.shape[0])
    keep = ~weak
    rows, cols, vals = rows[keep], cols[keep], vals[keep].copy()
    on_diag = rows == cols  # every row with a weak entry has a (positive) diagonal entry
    vals[on_diag] += lumped[rows[on_diag]]
    return CSRMatrix._from_sorted(rows, cols, vals, a.shape)


def _compacted(matrix, given):
    """A multigrid's own level operator kept for its products alone (``CSRMatrix.compact``);
    the caller's matrix ``given`` (a float64 multigrid's finest level) is left as it is."""
    return matrix if matrix is given else matrix.compact()


class AggregationAMG:
    """Smoothed-aggregation algebraic multigrid for a scalar SPD CSRMatrix (a preconditioner).

    Built once (topology only, for graph Laplacians), applied as a symmetric V-cycle with
    damped-Jacobi smoothing: ``amg(r)`` approximates ``A^-1 r`` for r of shape (n,) or (n, m),
    so it can be passed to ``pcg`` as ``precond``. Two pairwise matchings per level coarsen by
    about 4; the coarsest level (<= ``coarse_size`` nodes) is solved densely. The prolongator
    is smoothed with the weak entries filtered out (``prolongator_filter``, see
    ``PROLONGATOR_FILTER``; 0 smooths with the full matrix).
    """

    def __init__(self, a, *, coarse_size=200, max_levels=20, smooth_steps=1, dtype=np.float32,
                 prolongator_filter=PROLONGATOR_FILTER):
        self.levels = []  # (A, dinv, omega, P, R) per fine level
        self.dtype = np.dtype(dtype)
        self.smooth_steps = smooth_steps
        current = a
        while current.shape[0] > coarse_size and len(self.levels) < max_levels:
            level_matrix, dinv, rho = self._damping(current)
            agg, n_agg = self._aggregates(current, len(self.levels), by_pattern=False)
            if n_agg > current.shape[0] / MIN_COARSENING:
                # strengths graded smoothly leave mutual strongest neighbours rare
                agg, n_agg = self._aggregates(current, len(self.levels), by_pattern=False,
                                              jitter=GRADIENT_JITTER)
            if n_agg > current.shape[0] / MIN_COARSENING:
                # strong connections all along one direction (an anisotropic mesh) pair up
                # nodes in lines, and the levels densify: let the graph's shape decide
                agg, n_agg = self._aggregates(current, len(self.levels), by_pattern=True)
            if n_agg >= 0.9 * current.shape[0]:
                break  # coarsening stalled (graph without edges)
            # damping (dinv, rho) from the full matrix: the filtered one is no more than an
            # interpolation device (its diagonal may even vanish where all entries are weak)
            smoother = filter_weak(current, prolongator_filter) if prolongator_filter > 0 else current
            p = self._smoothed_prolongator(smoother, dinv, rho, agg, n_agg)
            r = transpose(p)
            coarse = symmetric_product(r, spmatmul(current, p))
            dt = self.dtype
            self.levels.append((_compacted(level_matrix, a), dinv.astype(dt),
                                dt.type(4.0 / (3.0 * rho)), _compacted(p.astype(dt), a),
                                _compacted(r.astype(dt), a)))
            current = coarse
        # Coarsening stalls on graphs of many tiny components (one aggregate each, no edges
        # left): then the level is (nearly) diagonal and a few Jacobi steps solve it, never
        # an O(n^3) dense inverse.
        self._set_coarsest(current, dense=current.shape[0] <= max(4 * coarse_size, 1000))

    def _damping(self, current):
        """A level's matrix in the cycle's float type, its inverse diagonal and the spectral
        radius of D^-1 A. The power iteration runs on the float copy, so the padded layout
        it builds is the one the cycles use (no float64 one for a coarse level that only
        the estimate would need)."""
        diag = current.diagonal()
        if np.any(diag <= 0):
            raise ValueError("AggregationAMG: the matrix must have a positive diagonal")
        dinv = 1.0 / diag
        level_matrix = current.astype(self.dtype)
        return level_matrix, dinv, _spectral_radius_dinv_a(level_matrix, dinv)

    def _set_coarsest(self, current, dense):
        """The coarsest level's solve: its dense inverse (pseudo-inverse when semi-definite)
        or, when not ``dense``, the matrix and inverse diagonal of its Jacobi steps."""
        if dense:
            matrix = current.toarray()
            inverse = (_spd_inverse(matrix) if matrix.shape[0] <= ELEMENTWISE_INVERSE_MAX
                       else None)
            if inverse is None:
                inverse = np.linalg.pinv(matrix)
            self.coarse_inverse = inverse.astype(self.dtype)
        else:
            self.coarse_inverse = None
            self.coarse_matrix = current.astype(self.dtype)
            diag = current.diagonal()
            self.coarse_dinv = np.where(diag > 0, 1.0 / np.where(diag > 0, diag, 1.0),
                                        0.0).astype(self.dtype)
        self.coarse_n = current.shape[0]

    def with_matrix(self, a):
        """A multigrid of another matrix ``a`` of the same graph (other weights) on this one's
        aggregates and prolongators: its Galerkin operators R A P, Jacobi damping and coarsest
        solve are ``a``'s own, so it preconditions ``a`` about as well as a multigrid built
        for it (the aggregates of a mesh's graph follow its shape more than its weights), at
        about half the cost (no matchings, no prolongator smoothing). The prolongators are
        shared, not copied. SPD for SPD ``a``, as the Galerkin products of any full-rank P
        are."""
        if a.shape != (self.levels[0][0].shape if self.levels else (self.coarse_n,) * 2):
            raise ValueError(f"AggregationAMG.with_matrix: a has shape {a.shape}, the "
                             f"multigrid's finest level another")
        out = AggregationAMG.__new__(AggregationAMG)
        out.levels, out.dtype, out.smooth_steps = [], self.dtype, self.smooth_steps
        dt = self.dtype
        current = a
        for _, _, _, p, r in self.levels:  # loop over levels
            level_matrix, dinv, rho = out._damping(current)
            coarse = symmetric_product(r, spmatmul(current, p))
            out.levels.append((_compacted(level_matrix, a), dinv.astype(dt),
                               dt.type(4.0 / (3.0 * rho)), p, r))
            current = coarse
        out._set_coarsest(current, dense=self.coarse_inverse is not None)
        return out

    @staticmethod
    def _aggregates(a, level, by_pattern, jitter=TIE_JITTER):
        """Two pairwise matchings: about 4 nodes per aggregate. The second matches on the
        aggregated graph (P0^T A P0 for the indicator P0 is the matrix with indices
        relabelled)."""
        agg, n_agg = _pairwise_aggregates(a, by_pattern=by_pattern, jitter=jitter)
        rows, cols, vals = a.to_coo()
        coarse_a = CSRMatrix.from_coo(agg[rows], agg[cols], vals, (n_agg, n_agg))
        agg2, n_agg2 = _pairwise_aggregates(coarse_a, seed=level + 1, by_pattern=by_pattern,
                                            jitter=jitter)
        return agg2[agg], n_agg2

    @staticmethod
    def _smoothed_prolongator(a, dinv, rho, agg, n_agg):
        """P = (I - omega D^-1 A) P0 with P0 the aggregate indicator, omega = 4 / (3 rho)."""
        omega = 4.0 / (3.0 * rho)
        rows, cols, vals = a.to_coo()
        n = a.shape[0]
        p_rows = np.r_[np.arange(n), rows]
        p_cols = np.r_[agg, agg[cols]]
        p_vals = np.r_[np.ones(n), -omega * dinv[rows] * vals]
        return CSRMatrix.from_coo(p_rows, p_cols, p_vals, (n, n_agg))

    @property
    def n_levels(self):
        return len(self.levels) + 1

    def _cycle(self, level, b):
        # b: (m, n) right-hand sides as rows (see CSRMatrix.matvec_columns)
        if level == len(self.levels):
            if self.coarse_inverse is not None:
                return b @ self.coarse_inverse.T
            dinv = self.coarse_dinv
            x = dinv * b
            for _ in range(COARSE_JACOBI_STEPS):  # symmetric: same steps every application
                x += 0.8 * dinv * (b - self.coarse_matrix.matvec_columns(x))
            return x
        a, dinv, omega, p, r = self.levels[level]
        dscale = dinv * omega
        x = dscale * b
        for _ in range(self.smooth_steps - 1):
            x += dscale * (b - a.matvec_columns(x))
        coarse_rhs = r.matvec_columns(b - a.matvec_columns(x))
        x += p.matvec_columns(self._cycle(level + 1, coarse_rhs))
        for _ in range(self.smooth_steps):
            x += dscale * (b - a.matvec_columns(x))
        return x

    def apply_rows(self, b, dtype=np.float64):
        """``A^-1`` approximated for right-hand sides stored as rows, b (m, n) -> (m, n) of
        ``dtype`` (a caller computing in the multigrid's own float type skips two casts)."""
        return self._cycle(0, np.asarray(b, dtype=self.dtype)).astype(dtype, copy=False)

    def __call__(self, r):
        # the cycle runs in self.dtype (float32 by default: half the memory traffic; PCG's
        # own recurrences stay float64, so only the preconditioner is approximate)
        r = np.asarray(r)
        if r.ndim == 1:
            return self._cycle(0, r[None].astype(self.dtype))[0].astype(np.float64)
        flat = r.reshape(r.shape[0], -1)
        xt = self._cycle(0, np.ascontiguousarray(flat.T, dtype=self.dtype))
        return np.ascontiguousarray(xt.T, dtype=np.float64).reshape(r.shape)
