"""Row-wise vector helpers shared by the LiDAR and perception code.

``np.cross`` handles any axes and broadcasting; on the (m, 3) stacks of a plane fit or a scan's
feature patches that handling costs more than the products themselves (measured: 1.2 ms of a
perception frame's 3 ms of cross products). The arithmetic here is ``np.cross``'s own, so the
results are the same bit for bit.
"""

from __future__ import annotations

import numpy as np


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product a x b of two (m, 3) arrays, (m, 3)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), np.result_type(a, b))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


__all__ = ["cross_rows"]
