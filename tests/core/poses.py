"""The real character poses of tests/data/poses/ (see its README for the provenance)."""

from pathlib import Path

import numpy as np

POSES_DIR = Path(__file__).resolve().parents[1] / "data" / "poses"

#: The pairs the real-character table is measured on: pose 1 to pose 5 of each character.
POSE_PAIRS = ("horse", "elephant", "lion", "face")


def load_pair(name, first=1, second=5):
    """Keys (two (n, 3) float64 arrays) and faces (T, 3) of poses ``first`` and ``second``."""
    data = np.load(POSES_DIR / f"{name}.npz")
    ids = [int(i) for i in data["pose_ids"]]
    keys = data["keys"].astype(np.float64)
    return keys[ids.index(first)], keys[ids.index(second)], data["faces"].astype(np.int64)


def load_poses(name):
    """All poses of a character: keys (K, n, 3) float64, faces (T, 3), pose ids (K,)."""
    data = np.load(POSES_DIR / f"{name}.npz")
    return (data["keys"].astype(np.float64), data["faces"].astype(np.int64),
            [int(i) for i in data["pose_ids"]])
