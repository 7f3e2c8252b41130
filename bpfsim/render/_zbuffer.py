"""The z-buffer triangle scan-converter of :func:`bpfsim.render.fake.rasterise` (numba).

Kept in its own module so that importing :mod:`bpfsim.render` does not import numba, and
so that numba can cache the compiled kernel on disk (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["zbuffer"]


@numba.njit(cache=True, nogil=True)
def zbuffer(uv, z, faces, znear, zbuf, fid):
    H, W = zbuf.shape
    for t in range(faces.shape[0]):
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        if z[a] < znear or z[b] < znear or z[c] < znear:
            continue
        x0, y0 = uv[a, 0], uv[a, 1]
        x1, y1 = uv[b, 0], uv[b, 1]
        x2, y2 = uv[c, 0], uv[c, 1]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if abs(area) < 1e-12:
            continue
        c0 = max(int(np.ceil(min(x0, x1, x2))), 0)
        c1 = min(int(np.floor(max(x0, x1, x2))), W - 1)
        r0 = max(int(np.ceil(min(y0, y1, y2))), 0)
        r1 = min(int(np.floor(max(y0, y1, y2))), H - 1)
        inv = 1.0 / area
        for r in range(r0, r1 + 1):
            for col in range(c0, c1 + 1):
                w0 = ((x1 - col) * (y2 - r) - (x2 - col) * (y1 - r)) * inv
                w1 = ((x2 - col) * (y0 - r) - (x0 - col) * (y2 - r)) * inv
                w2 = 1.0 - w0 - w1
                if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                    d = w0 * z[a] + w1 * z[b] + w2 * z[c]
                    if d < zbuf[r, col]:
                        zbuf[r, col] = d
                        fid[r, col] = t
