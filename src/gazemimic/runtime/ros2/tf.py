"""A small TF buffer: the latest transform of each frame (from /tf and /tf_static), and the position
of one frame's origin in another. Pure (no cyclonedds, no clock of its own: `now` is passed in).

Bounded: at most `max_frames` frames are kept (others are refused and counted), chains are followed
for at most `MAX_CHAIN` links, and a transform that is not finite, or whose rotation is no
quaternion, is refused.
"""

from __future__ import annotations

import math

MAX_CHAIN = 32
MAX_FRAMES = 4096


def _rotate(q, v):
    x, y, z, w = q
    # v' = v + 2w (q x v) + 2 q x (q x v)
    cx, cy, cz = y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0]
    ccx, ccy, ccz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return (v[0] + 2 * (w * cx + ccx), v[1] + 2 * (w * cy + ccy), v[2] + 2 * (w * cz + ccz))


def _clean(frame: str) -> str:
    return frame[1:] if frame.startswith("/") else frame


class TfBuffer:
    def __init__(self, max_frames: int = MAX_FRAMES):
        self.max_frames = max_frames
        # child -> (parent, translation, unit quaternion (x, y, z, w), received at, static)
        self.frames: dict[str, tuple] = {}
        self.counts = {"transforms": 0, "invalid": 0, "full": 0, "older": 0}

    def set(self, parent: str, child: str, translation, rotation, received: float, static: bool = False) -> bool:
        """Keep a transform; `received` is when it holds (its header stamp on the caller's clock, or its
        arrival): one older than the frame's transform held now is refused (`older`), so that a late
        message never moves a frame back in time."""
        parent, child = _clean(parent), _clean(child)
        t = tuple(float(v) for v in translation)
        q = tuple(float(v) for v in rotation)
        if (
            not parent
            or not child
            or parent == child
            or len(child) > 256
            or len(parent) > 256
            or not all(math.isfinite(v) for v in t + q)
        ):
            self.counts["invalid"] += 1
            return False
        n = math.sqrt(sum(v * v for v in q))
        if not 0.5 < n < 1.5:  # not a rotation (an all-zero quaternion, a garbled one)
            self.counts["invalid"] += 1
            return False
        if child not in self.frames and len(self.frames) >= self.max_frames:
            self.counts["full"] += 1
            return False
        held = self.frames.get(child)
        if held is not None and not static and not held[4] and received < held[3]:
            self.counts["older"] += 1
            return False
        self.frames[child] = (parent, t, tuple(v / n for v in q), received, static)
        self.counts["transforms"] += 1
        return True

    def has(self, frame: str) -> bool:
        return frame in self.frames

    def _chain(self, frame: str, now: float, max_age_s: float) -> list[str] | None:
        """[frame, its parent, ..., the root]; None when a link is too old or the chain too long."""
        chain = [frame]
        while frame in self.frames:
            parent, _t, _q, received, static = self.frames[frame]
            if not static and now - received > max_age_s:
                return None
            frame = parent
            if frame in chain or len(chain) > MAX_CHAIN:
                return None
            chain.append(frame)
        return chain

    def origin_in(self, target: str, source: str, now: float, max_age_s: float) -> tuple[float, float, float] | None:
        """Where `source`'s origin is in `target` (metres), or None (no path, too old, a loop)."""
        target, source = _clean(target), _clean(source)
        up = self._chain(source, now, max_age_s)
        down = self._chain(target, now, max_age_s)
        if up is None or down is None:
            return None
        common = next((f for f in up if f in set(down)), None)
        if common is None:
            return None
        p = (0.0, 0.0, 0.0)
        for f in up[: up.index(common)]:  # source -> common
            _parent, t, q, _r, _s = self.frames[f]
            r = _rotate(q, p)
            p = (r[0] + t[0], r[1] + t[1], r[2] + t[2])
        for f in reversed(down[: down.index(common)]):  # common -> target: the inverse transforms
            _parent, t, q, _r, _s = self.frames[f]
            d = (p[0] - t[0], p[1] - t[1], p[2] - t[2])
            p = _rotate((-q[0], -q[1], -q[2], q[3]), d)
        return p if all(math.isfinite(v) for v in p) else None
