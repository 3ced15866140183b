"""Reference graph computations for the core tests, written the plain way."""

from collections import deque

import numpy as np


def queue_bfs_distances(rows, cols, n, sources):
    """Hop distances (n,) from ``sources`` over the directed entries (rows[i] -> cols[i]) by a
    textbook queue BFS, one node at a time; -1 where no source reaches."""
    neighbours = [[] for _ in range(n)]
    for r, c in zip(np.asarray(rows).tolist(), np.asarray(cols).tolist()):
        neighbours[r].append(c)
    dist = [-1] * n
    queue = deque()
    for s in sources:
        dist[s] = 0
        queue.append(s)
    while queue:
        node = queue.popleft()
        for other in neighbours[node]:
            if dist[other] < 0:
                dist[other] = dist[node] + 1
                queue.append(other)
    return np.array(dist)
