"""The mesh closure's numpy solves beside scipy's sparse direct solvers (a comparison only).

Run from the repository root with a Python that has numpy and scipy (the core venv has no
scipy; for example a venv with ``pip install "numpy<2" scipy``):

    python tests/bench/bench_closure_scipy.py [--pairs elephant] [--cylinders 1e4,1e5]

The extension's runtime is numpy only; this measures what bundling scipy would buy, on the
same prepared ``MeshClosure``, in the same run:

- positions: the fixed weighted Laplacian (anchors eliminated) factored once by SuperLU
  (``splu``; scipy has no sparse Cholesky) against the numpy PCG with its multigrid, on the
  same right-hand side; time of the factorization (a preparation cost) and of one solve.
- frames: the connection Laplacian at f (it changes with f) factored per in-between, against
  the numpy frame solve (warm start, Lie step, PCG); and SuperLU of the fixed scalar dual
  Laplacian used as the gauge preconditioner instead of the multigrid.

Prints a table and writes out/bench/closure_scipy.json. Not collected by pytest.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

import scipy  # noqa: E402
import scipy.sparse as sps  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

from addon.core import mesh_closure as mc  # noqa: E402
from addon.core.topology import triangulate  # noqa: E402
from tests.bench.bench_mesh_closure import bent_cylinder  # noqa: E402
from tests.core.poses import load_pair  # noqa: E402


def to_scipy(a):
    return sps.csr_matrix((a.data, a.indices, a.indptr), shape=a.shape)


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def frame_matrix_scipy(closure, rel):
    """The connection Laplacian (3T x 3T) at relative rotations rel, anchors eliminated
    (identity rows), as a scipy CSC matrix."""
    full = closure.frame_matrix(rel, closure.pair_weight)
    n = closure.n_triangles
    nbr, blocks = full.neighbours, full.blocks
    rows, cols, vals = [], [], []
    ii, jj = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    for s in range(nbr.shape[0]):
        r = (3 * np.arange(n)[:, None, None] + ii).ravel()
        c = (3 * nbr[s][:, None, None] + jj).ravel()
        rows.append(r)
        cols.append(c)
        vals.append(blocks[s].ravel())
    diag = np.repeat(full.diag, 3)
    rows.append(np.arange(3 * n))
    cols.append(np.arange(3 * n))
    vals.append(diag)
    a = sps.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(3 * n, 3 * n))
    fixed = np.zeros(3 * n, bool)
    fixed[(3 * closure.anchor_tris[:, None] + np.arange(3)).ravel()] = True
    keep = sps.diags((~fixed).astype(float))
    return (keep @ a @ keep + sps.diags(fixed.astype(float))).tocsc(), fixed


def compare(name, v0, v1, tris, f=0.5, frame_lu_max=25000):
    row = {"case": name, "vertices": int(v0.shape[0]), "triangles": int(tris.shape[0])}
    t_prep, closure = timed(lambda: mc.MeshClosure(v0, v1, tris))
    row["numpy_prepare_s"] = t_prep
    t_all, _ = timed(lambda: closure.solve(f))
    row["numpy_inbetween_s"] = t_all
    row["numpy_frame_iterations"] = closure.last_report["frames"]["iterations"]

    line = closure.straight_line(f)
    local = closure.local_edges(f)
    rel = closure.relative_rotations(f, local, closure.blended_dihedrals(f, line))
    t_frames, frames = timed(lambda: closure.solve_frames(f, rel))
    row["numpy_frames_s"] = t_frames
    t_pos, x_np = timed(lambda: closure.solve_positions(f, frames, local))
    row["numpy_positions_s"] = t_pos

    # positions by SuperLU of the fixed matrix: same right-hand side as solve_positions
    lap = to_scipy(closure.laplacian_fixed).tocsc()
    t_fact, lu = timed(lambda: spla.splu(lap, permc_spec="MMD_AT_PLUS_A"))
    row["scipy_positions_factor_s"] = t_fact
    d = (local[:, :, 0:1] * frames[:, None, :, 0] + local[:, :, 1:2] * frames[:, None, :, 1]
         + local[:, :, 2:3] * frames[:, None, :, 2])
    d = np.concatenate([d, d[:, 1:2] - d[:, 0:1]], axis=1).reshape(-1, 3)
    n = closure.n_vertices
    wd = d * closure._edge_weight[:, None]
    rhs = np.stack([np.bincount(closure._edge_b, wd[:, j], n)
                    - np.bincount(closure._edge_a, wd[:, j], n) for j in range(3)], axis=1)
    x_line = closure.straight_line(f)
    fixed = closure.fixed_vertices
    # b' = b - A[:, fixed] x_fixed on the free rows, x_fixed on the fixed ones
    xf = np.zeros((n, 3))
    xf[fixed] = x_line[fixed]
    rhs = rhs - to_scipy(closure.laplacian).dot(xf)
    rhs[fixed] = x_line[fixed]
    t_sol, x_sp = timed(lambda: lu.solve(rhs))
    row["scipy_positions_solve_s"] = t_sol
    size = float(np.linalg.norm(v0.max(0) - v0.min(0)))
    x_np_same = closure.solve_positions(f, frames, local)
    row["positions_max_difference_of_size"] = float(
        np.abs(x_np_same - x_np_same[fixed[0]] - (x_sp - x_sp[fixed[0]])).max() / size)

    # the numpy frame PCG with SuperLU of the scalar dual Laplacian as gauge preconditioner
    dual = to_scipy(closure._dual_fixed).tocsc()
    t_dfact, lud = timed(lambda: spla.splu(dual, permc_spec="MMD_AT_PLUS_A"))
    saved = closure.frame_precond_scalar
    closure.frame_precond_scalar = lambda r: lud.solve(np.asarray(r, dtype=np.float64))
    t_lu_frames, _ = timed(lambda: closure.solve_frames(f, rel))
    row["scipy_dual_lu_factor_s"] = t_dfact
    row["scipy_dual_lu_frames_s"] = t_lu_frames
    row["scipy_dual_lu_frame_iterations"] = closure.last_report["frames"]["iterations"]
    closure.frame_precond_scalar = saved
    # frames: the f-dependent connection Laplacian factored per in-between (SuperLU's fill
    # makes this minutes at 1e5 triangles: only below frame_lu_max)
    if closure.n_triangles > frame_lu_max:
        return row
    t_build, (a3, fixed3) = timed(lambda: frame_matrix_scipy(closure, rel))
    t_ffact, lu3 = timed(lambda: spla.splu(a3, permc_spec="MMD_AT_PLUS_A"))
    g_fixed = np.zeros((3 * closure.n_triangles, 2))
    # anchors at identity (the solve's own coordinates): G = F^T rows 0, 1 of the identity
    at = closure.anchor_tris
    g_fixed[3 * at + 0, 0] = 1.0
    g_fixed[3 * at + 1, 1] = 1.0
    full = closure.frame_matrix(rel, closure.pair_weight)
    g3 = g_fixed.reshape(-1, 3, 2)
    b3 = -full.matvec(g3).reshape(-1, 2)
    b3[fixed3] = g_fixed[fixed3]
    t_fsol, _ = timed(lambda: lu3.solve(b3))
    row["scipy_frames_build_s"] = t_build
    row["scipy_frames_factor_s"] = t_ffact
    row["scipy_frames_solve_s"] = t_fsol

    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", default="elephant")
    parser.add_argument("--cylinders", default="1e4,1e5")
    parser.add_argument("--frame-lu-max", type=int, default=25000,
                        help="factor the frame system per in-between up to this many triangles")
    args = parser.parse_args()
    sizes = {"1e4": (100, 100), "4e4": (200, 200), "1e5": (250, 400)}
    cases = []
    for name in filter(None, args.pairs.split(",")):
        v0, v1, faces = load_pair(name)
        cases.append((name, v0, v1, triangulate(faces)[0]))
    for size in filter(None, args.cylinders.split(",")):
        cases.append((f"cylinder {size}",) + bent_cylinder(*sizes[size]))
    rows = []
    for case in cases:
        row = compare(*case, frame_lu_max=args.frame_lu_max)
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                          for k, v in row.items()}), flush=True)
    out = REPO / "out" / "bench" / "closure_scipy.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "scipy": scipy.__version__,
                               "numpy": np.__version__,
                               "load_average_1_5_15": list(os.getloadavg())}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
