"""numpy's sum of a contiguous axis, in its order, for compiled loops (numba): its
pairwise summation (numpy/_core/src/umath/loops_utils.h.src, ``pairwise_sum``), so a
compiled loop that sums what numpy summed gets numpy's result to the last bit."""

from __future__ import annotations

import math

import numpy as np

from smartgait.adaptor.compiled import compiled

_BLOCK = 128
"""numpy's pairwise-summation block (PW_BLOCKSIZE)."""


@compiled
def block_sum(a, start, n):
    """numpy's pairwise sum of ``a[start:start + n]`` for n <= _BLOCK: eight running sums
    combined as a tree, then the tail (numpy/_core/src/umath/loops_utils.h.src)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[start + i]
        return res
    r = np.empty(8)
    for j in range(8):
        r[j] = a[start + j]
    i = 8
    while i < n - (n % 8):
        for j in range(8):
            r[j] += a[start + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@compiled
def pairwise_sum(a):
    """numpy's sum of the 1-d array ``a``, in its order: blocks of at most _BLOCK, halved
    (at a multiple of 8) until they fit, the halves' sums added. The halving is walked
    with a stack of its own: numba's on-disk cache mishandles a recursive function."""
    n = a.shape[0]
    if n <= _BLOCK:
        return 0.0 + block_sum(a, 0, n)  # numpy's reduction starts at +0.0: no -0.0 sum
    depth = 2 * int(math.log2(n)) + 4
    starts = np.empty(depth, np.int64)
    counts = np.empty(depth, np.int64)
    stages = np.empty(depth, np.int64)  # 0: new; 1: left half summed; 2: both
    values = np.empty(depth)
    starts[0], counts[0], stages[0] = 0, n, 0
    top, kept = 1, 0  # frames on the stack; sums kept
    while top > 0:
        start, count, stage = starts[top - 1], counts[top - 1], stages[top - 1]
        if count <= _BLOCK:
            top -= 1
            values[kept] = block_sum(a, start, count)
            kept += 1
            continue
        half = count // 2
        half -= half % 8
        if stage == 0:
            stages[top - 1] = 1
            starts[top], counts[top], stages[top] = start, half, 0
            top += 1
        elif stage == 1:
            stages[top - 1] = 2
            starts[top], counts[top], stages[top] = start + half, count - half, 0
            top += 1
        else:
            top -= 1
            kept -= 1
            values[kept - 1] = values[kept - 1] + values[kept]
    return 0.0 + values[0]
