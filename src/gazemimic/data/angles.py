"""Angle conventions shared by every stage: signed degrees, 0 = straight ahead, + = right.

Unity reports `eulerAngles` in [0, 360) and rotations as left-handed quaternions (y up, z forward)
applied in Z, X, Y order (roll, then pitch, then yaw). Everything downstream wants one signed range,
so angles are wrapped to (-180, 180] once, here, and nowhere else.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

# A unit quaternion's norm may drift by float32 rounding in the logger (~1e-7); anything further off
# than this is not a rotation the tracker meant (see ingest's tracking-lost rule).
QUATERNION_NORM_TOLERANCE = 1e-3


_BLOCK = 1 << 15  # elements per step of _mod360: its temporaries stay small (and in cache)


def _mod360(y: FloatArray) -> None:
    """np.mod(y, 360.0, out=y), bit for bit, without the division where it is not needed.

    On (0, 720), which holds every Unity angle plus 180, np.mod is y or y - 360: fmod is exact there
    (y - 360 is representable, Sterbenz's lemma), no sign fix-up applies, and 360 gives +0.0 either way.
    Anything else (zero, negative, large, NaN, inf) takes np.mod itself.
    """
    if y.size and y.flags.c_contiguous and 0.0 < y.min() and y.max() < 720.0:
        flat = y.reshape(-1)  # a view: y is contiguous
        for start in range(0, flat.size, _BLOCK):
            block = flat[start : start + _BLOCK]
            block -= 360.0 * (block >= 360.0)  # branch-free: 10x faster than np.mod, and than a masked subtract
    else:
        np.mod(y, 360.0, out=y)


def wrap180(deg: npt.ArrayLike, *, in_place: bool = False) -> FloatArray:
    """Map angles in degrees to (-180, 180]: ((a + 180) mod 360) - 180, with -180 reported as 180.

    NaN stays NaN. Works on scalars and arrays (always returns an ndarray of float64). in_place: `deg`
    is a float64 array the caller no longer needs, wrapped and returned without a copy.
    """
    # a copy unless allowed, so the steps below can work in place (2x faster)
    out = (
        deg if in_place and isinstance(deg, np.ndarray) and deg.dtype == np.float64 else np.array(deg, dtype=np.float64)
    )
    out += 180.0
    _mod360(out)
    out -= 180.0
    # np.mod can round up to 360 for tiny negative inputs, which lands on +180 here, which is fine;
    # exactly -180 is the one value outside the half-open range.
    out[out == -180.0] = 180.0
    return out


def circular_difference(a_deg: npt.ArrayLike, b_deg: npt.ArrayLike) -> FloatArray:
    """The signed smallest difference a - b in degrees, in (-180, 180] (so 179 vs -179 is -2)."""
    return wrap180(np.asarray(a_deg, dtype=np.float64) - np.asarray(b_deg, dtype=np.float64))


def quaternion_norm(qx: npt.ArrayLike, qy: npt.ArrayLike, qz: npt.ArrayLike, qw: npt.ArrayLike) -> FloatArray:
    x, y, z, w = (np.asarray(c, dtype=np.float64) for c in (qx, qy, qz, qw))
    return np.sqrt(x * x + y * y + z * z + w * w)


def yaw_pitch_roll_from_quaternion(
    qx: npt.ArrayLike, qy: npt.ArrayLike, qz: npt.ArrayLike, qw: npt.ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unity `transform.rotation` -> (yaw, pitch, roll) in degrees, each in (-180, 180].

    The inverse of Unity's Quaternion.Euler(pitch, yaw, roll) (Y-X-Z order): yaw is eulerAngles.y
    (+ = turned right), pitch eulerAngles.x (+ = looking down, Unity's sign), roll eulerAngles.z.
    The quaternion is normalised first because the closed forms below assume a unit quaternion and
    the logger writes float32 components; q and -q give the same angles. Pitch is clipped into asin's
    domain so a rounding error never makes it NaN.
    """
    x, y, z, w = (np.asarray(c, dtype=np.float64) for c in (qx, qy, qz, qw))
    n = quaternion_norm(x, y, z, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        x, y, z, w = x / n, y / n, z / n, w / n
    yaw = np.arctan2(2.0 * (x * z + w * y), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * x - y * z), -1.0, 1.0))
    roll = np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z))
    return wrap180(np.degrees(yaw)), wrap180(np.degrees(pitch)), wrap180(np.degrees(roll))


def quaternion_from_yaw_pitch_roll(
    yaw_deg: npt.ArrayLike, pitch_deg: npt.ArrayLike = 0.0, roll_deg: npt.ArrayLike = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Unity's Quaternion.Euler(pitch, yaw, roll) as (qx, qy, qz, qw): q = qy(yaw) * qx(pitch) * qz(roll).

    The inverse of `yaw_pitch_roll_from_quaternion`; simulators and tests use it to write quaternion logs.
    """
    hy, hp, hr = (np.radians(np.asarray(a, dtype=np.float64)) / 2.0 for a in (yaw_deg, pitch_deg, roll_deg))
    cy, sy = np.cos(hy), np.sin(hy)
    cp, sp = np.cos(hp), np.sin(hp)
    cr, sr = np.cos(hr), np.sin(hr)
    # Hamilton product of (0, sy, 0, cy) * (sp, 0, 0, cp) * (0, 0, sr, cr), written out.
    qx = cy * sp * cr + sy * cp * sr
    qy = sy * cp * cr - cy * sp * sr
    qz = cy * cp * sr - sy * sp * cr
    qw = cy * cp * cr + sy * sp * sr
    return qx, qy, qz, qw
