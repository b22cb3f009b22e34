"""sin and exp computed alike on every CPU, for the simulator (data/simulate.py, data/race.py).

Only + - * and rint (each correctly rounded by IEEE 754, so the same bits on every CPU), never np.sin or
np.exp, whose SIMD kernels differ by an ulp between CPUs (issue #11: truth.parquet differed).
"""

from __future__ import annotations

import math

import numpy as np

_SIN_TAYLOR = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(11))  # 1, -1/3!, 1/5!, ..., 1/21!
_EXP_TAYLOR = tuple(1.0 / math.factorial(k) for k in range(15))  # 1, 1, 1/2!, ..., 1/14!
_LN2 = 0.6931471805599453  # the double nearest ln 2, written out rather than asked of a libm


def _horner(coeffs: tuple[float, ...], x: np.ndarray) -> np.ndarray:
    out = np.full_like(x, coeffs[-1])
    for c in reversed(coeffs[:-1]):
        out = out * x + c  # two ufunc calls, never fused into an FMA
    return out


def sin(x) -> np.ndarray:
    """sin(x) within 1e-13 for |x| < 300 (1e-12 for |x| < 1e4: the range reduction), bit-identical on every CPU."""
    x = np.asarray(x, dtype=np.float64)
    r = x - np.rint(x / (2 * math.pi)) * (2 * math.pi)  # [-pi, pi]
    r = np.where(r > math.pi / 2, math.pi - r, np.where(r < -math.pi / 2, -math.pi - r, r))  # sin(pi - r) = sin r
    return r * _horner(_SIN_TAYLOR, r * r)  # |r| <= pi/2: the x^23 term is < 1e-17


def exp(x) -> np.ndarray:
    """exp(x) within 1e-13 (relative) for |x| <= 700, bit-identical on every CPU."""
    x = np.clip(np.asarray(x, dtype=np.float64), -700.0, 700.0)
    k = np.rint(x / _LN2)
    r = x - k * _LN2  # |r| <= ln2 / 2: the r^15 term is < 1e-18
    return np.ldexp(_horner(_EXP_TAYLOR, r), k.astype(np.int32))  # exact scaling by 2^k
