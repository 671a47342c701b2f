"""sensor_msgs/PointCloud2 <-> numpy structured arrays, for any field layout.

PointCloud2 describes its points with (name, offset, datatype, count) fields; reading builds a
numpy dtype from them (so padding, field order and extra fields are all handled) and writing
packs a structured array the same way.
"""

from __future__ import annotations

import numpy as np

# sensor_msgs/PointField datatypes
_POINTFIELD_DTYPES = {1: np.int8, 2: np.uint8, 3: np.int16, 4: np.uint16, 5: np.int32,
                      6: np.uint32, 7: np.float32, 8: np.float64}
_DTYPE_CODES = {np.dtype(v).str.lstrip("<>|="): k for k, v in _POINTFIELD_DTYPES.items()}


def fields_dtype(fields: list[tuple[str, int, int, int]], point_step: int, big_endian: bool = False) -> np.dtype:
    """numpy dtype of one point from PointCloud2 fields (name, offset, datatype, count)."""
    order = ">" if big_endian else "<"
    names, formats, offsets = [], [], []
    for name, offset, datatype, count in fields:
        if datatype not in _POINTFIELD_DTYPES:
            raise ValueError(f"PointField {name!r} has unknown datatype {datatype}")
        base = np.dtype(_POINTFIELD_DTYPES[datatype]).newbyteorder(order)
        names.append(name)
        formats.append(base if count == 1 else (base, count))
        offsets.append(offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


def to_structured(data: bytes | np.ndarray, fields: list[tuple[str, int, int, int]], point_step: int,
                  n_points: int, big_endian: bool = False) -> np.ndarray:
    """Decode PointCloud2 data into a structured array of ``n_points`` points."""
    dt = fields_dtype(fields, point_step, big_endian)
    buf = np.frombuffer(memoryview(data), dtype=np.uint8)
    if buf.size < n_points * point_step:
        raise ValueError(f"PointCloud2 data holds {buf.size} bytes, {n_points} points of "
                         f"{point_step} bytes need {n_points * point_step}")
    return np.frombuffer(buf[: n_points * point_step].tobytes(), dtype=dt, count=n_points)


def from_columns(columns: dict[str, np.ndarray]) -> tuple[np.ndarray, list[tuple[str, int, int, int]], int]:
    """Pack columns into (bytes as uint8 array, fields, point_step), 4-byte aligned fields."""
    fields = []
    offset = 0
    n = len(next(iter(columns.values())))
    for name, col in columns.items():
        col = np.asarray(col)
        size = col.dtype.itemsize
        offset = (offset + size - 1) // size * size
        fields.append((name, offset, _DTYPE_CODES[col.dtype.str.lstrip("<>|=")], 1))
        offset += size
    step = (offset + 3) // 4 * 4
    dt = fields_dtype(fields, step)
    arr = np.zeros(n, dtype=dt)
    for name, col in columns.items():
        arr[name] = col
    return np.frombuffer(arr.tobytes(), dtype=np.uint8), fields, step
