"""Point cache files (.pc2): the format Blender's Mesh Cache modifier reads.

Layout (little endian): ``b"POINTCACHE2\\0"``, int32 version (1), int32 points, float32
start frame, float32 sampling (frames per sample), int32 samples, then samples x points x 3
float32 coordinates.
"""

import os
import struct

import numpy as np

_HEADER = struct.Struct("<12siiffi")
_MAGIC = b"POINTCACHE2\0"


def write_pc2(path, positions, *, start=1.0, sampling=1.0):
    """Write (samples, points, 3) positions to ``path`` atomically (temp file + rename).

    Raises OSError (with the path) when the file cannot be written.
    """
    positions = np.ascontiguousarray(positions, dtype="<f4")
    if positions.ndim != 3 or positions.shape[2] != 3:
        raise ValueError(f"pc2 positions must be (samples, points, 3), got {positions.shape}")
    samples, points, _ = positions.shape
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise OSError(f"Cannot write point cache {path}: folder {directory} does not exist")
    temporary = f"{path}.tmp{os.getpid()}"
    with open(temporary, "wb") as stream:
        stream.write(_HEADER.pack(_MAGIC, 1, points, float(start), float(sampling), samples))
        stream.write(positions.tobytes())
    os.replace(temporary, path)


def read_pc2(path):
    """Read a .pc2 file: returns (positions (samples, points, 3) float32, start, sampling)."""
    with open(path, "rb") as stream:
        magic, version, points, start, sampling, samples = _HEADER.unpack(
            stream.read(_HEADER.size))
        if magic != _MAGIC:
            raise ValueError(f"{path} is not a pc2 file (header {magic!r})")
        data = np.frombuffer(stream.read(samples * points * 12), dtype="<f4")
    return data.reshape(samples, points, 3), start, sampling
