"""The pointer's memory of seen windows, kept as the stretches of scene they come from.

A window weighs exp(-d2 / bandwidth) by its squared distance d2 to the input, and the correction is
sum_m w_m delta_m with w = k / (floor + sum k) (see `gazemimic.models.pointer`). Training stores every
window of the scene it learns from, so the stored windows overlap: window m + 1 is window m one step
later. Keeping the steps once (scenario 2: 1,005 steps x 24 instead of 976 windows x 720) makes the
memory 0.1 MB in the checkpoint, and a robot's decision reads 0.5 MB of tables instead of 2.8 MB, which
is what the memory cost at batch 1 (#28 §4):

- the input's steps tb .. tb + b - 1 against stored steps q .. q + b - 1 is one MatMul, g[t, q]
  (`block`: b = 5 for 30-step windows);
- the window that starts at p is the diagonal sum over t of g[t, p + tb]: flattening g, padding it by
  T and reading it back with rows b longer puts that diagonal in column p;
- |input step|^2 rides in the same MatMul as an extra column, and the floor is one more column whose
  diagonal is zero, so that the weights are a softmax (d2 < 0 is rounding, and needs no clamp).

Both the training form and the exported graph call `recall`, so torch and onnxruntime do the same
arithmetic on the same float32 tables: the export's parity check stays at the kernels' rounding.
Steps are centred on their mean first: d2 is the same, and the terms that cancel in it are a quarter
to a half as large (|window|^2 170 -> 45 in scenario 1, 128 -> 54 in scenario 2).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch

MEMORY_BANDWIDTH = 0.25  # squared raw-feature distance; one 0/1 cue one step off weighs exp(-4)
MEMORY_FLOOR = 0.01  # kernel mass below which a window counts as unseen
_OUT = -1e30  # the log-weight of a column where no stored window starts
_BLOCK = 1 << 22  # floats of g held at once by the training form's recall


def stretches(windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(steps (L, F), starts (L,) the index of the window that starts at each step, -1 where none) for
    windows (M, T, F): each window is followed by one whose first T - 1 steps are its last T - 1."""
    M, T = windows.shape[:2]
    by_head: dict[bytes, list[int]] = {}
    for m in range(M):
        by_head.setdefault(windows[m, :-1].tobytes(), []).append(m)
    nxt, has_prev = np.full(M, -1), np.zeros(M, bool)
    for m in range(M):
        for cand in by_head.get(windows[m, 1:].tobytes(), []):
            if cand != m and not has_prev[cand]:
                nxt[m], has_prev[cand] = cand, True
                break
    steps: list[np.ndarray] = []
    starts: list[int] = []
    seen = np.zeros(M, bool)
    # chain heads first; then whatever is left is a cycle, entered anywhere
    for first in [*np.flatnonzero(~has_prev), *range(M)]:
        m, chain = int(first), []
        while m >= 0 and not seen[m]:
            seen[m] = True
            chain.append(m)
            m = int(nxt[m])
        if chain:
            steps += [windows[c, 0] for c in chain] + list(windows[chain[-1], 1:])
            starts += chain + [-1] * (T - 1)
    if not steps:
        return np.zeros((0, windows.shape[2]), windows.dtype), np.zeros(0, np.int64)
    return np.stack(steps), np.asarray(starts, np.int64)


class Tables(NamedTuple):
    """What `recall` reads, fixed once the memory is built."""

    centre: torch.Tensor  # (F,) the stored steps' mean
    # (b F + 1, L + T): column q is stored steps q .. q + b - 1, centred, * 2 / bandwidth, then -1 / bandwidth
    # (the input's |steps|^2 rides in the last row); the last T columns are zero
    steps: torch.Tensor
    bias: torch.Tensor  # (L + T + b,) -|window|^2 / bandwidth where a window starts, log floor at L, else _OUT
    delta: torch.Tensor  # (L + T + b, C) each starting window's correction, zero elsewhere


def block(window: int) -> int:
    """Steps per row of the recall's MatMul: the largest divisor of the window up to 5. Fewer, longer rows
    make the diagonal sum's copies smaller (at b = 5 a sixth of b = 1's) for the same multiplications."""
    return max(b for b in range(1, 6) if window % b == 0)


def tables(steps: torch.Tensor, starts: torch.Tensor, delta: torch.Tensor, window: int) -> Tables:
    """The recall's tables for stored steps (L, F), starts (L,) (the window index, -1 where none) and
    the windows' corrections (M, C); computed in float64, kept in the steps' dtype."""
    T, (L, F), C, b = window, steps.shape, delta.shape[1], block(window)
    s = steps.double()
    centre = s.mean(0)
    c = s - centre
    mat = torch.zeros(b * F + 1, L + T, dtype=torch.float64)
    for i in range(b):  # column q holds steps q .. q + b - 1
        mat[i * F : (i + 1) * F, : L - i] = c[i:].T * (2.0 / MEMORY_BANDWIDTH)
    mat[b * F, :L] = -1.0 / MEMORY_BANDWIDTH
    bias = torch.full((L + T + b,), _OUT, dtype=torch.float64)
    out = torch.zeros(L + T + b, C, dtype=torch.float64)
    at = torch.nonzero(starts >= 0).flatten()
    if len(at):
        norms = c.square().sum(1).unfold(0, T, 1).sum(1)  # (L - T + 1,) each window's |steps|^2
        bias[at] = -norms[at] / MEMORY_BANDWIDTH
        out[at] = delta.double()[starts[at]]
    bias[L] = math.log(MEMORY_FLOOR)  # its diagonal meets only the zero columns: weight floor / (floor + sum k)
    kept = steps.dtype  # float32, as the graph runs; a float64 net (tests) keeps float64
    return Tables(centre.to(kept), mat.to(kept), bias.to(kept), out.to(kept))


def recall(z: torch.Tensor, t: Tables, window: int) -> torch.Tensor:
    """(B, 1, C) the memory's log-probability correction for windows z (B, T, F), in one pass.

    The sizes are Python ints (`window`, the tables'), so that an exported graph has no shape arithmetic."""
    F, width = int(t.centre.shape[0]), int(t.steps.shape[1])
    b = (int(t.steps.shape[0]) - 1) // F
    K = window // b
    zc = (z - t.centre).reshape(-1, K, b * F)  # row j: input steps j b .. j b + b - 1
    g = torch.matmul(torch.cat([zc, zc.square().sum(-1, keepdim=True)], dim=-1), t.steps)  # (B, K, L + T)
    # row j of the flat g padded by T, read in rows of width + b, is g[j, p + j b] at column p: a column's
    # sum is the window that starts at stored step p against the input, minus |input|^2
    skew = torch.nn.functional.pad(g.reshape(-1, K * width), (0, window)).reshape(-1, K, width + b)
    log_k = torch.matmul(torch.ones(1, K, dtype=z.dtype), skew) + t.bias  # (B, 1, L + T + b): -d2 / bandwidth
    return torch.matmul(torch.softmax(log_k, dim=-1), t.delta)


def recall_blocks(z: torch.Tensor, t: Tables, window: int) -> torch.Tensor:
    """(B, C) `recall` over a large batch, a block of windows at a time (g is B x T x (L + T) floats)."""
    n = max(1, _BLOCK // (window * t.steps.shape[1] // block(window)))
    if len(z) == 0:
        return z.new_zeros(0, t.delta.shape[1])
    return torch.cat([recall(z[i : i + n], t, window) for i in range(0, len(z), n)]).reshape(len(z), -1)
