"""The kept rows as samples: times in seconds, orientations as signed degrees, the samples table."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from gazemimic.config import FormatProfile
from gazemimic.data.angles import wrap180, yaw_pitch_roll_from_quaternion
from gazemimic.data.ingest.parse import ParsedField

SAMPLES_SCHEMA = pa.schema(
    [
        ("participant", pa.string()),
        ("time_s", pa.float64()),
        ("yaw_deg", pa.float64()),
        ("pitch_deg", pa.float64()),
        ("roll_deg", pa.float64()),
        ("tracked", pa.bool_()),
        ("source_row", pa.int64()),
    ]
)
# The same in memory, with the participant dictionary-encoded: one id per file, so building and writing
# it never touches millions of strings. samples.parquet still reads back as SAMPLES_SCHEMA.
SAMPLES_TABLE_SCHEMA = SAMPLES_SCHEMA.set(0, pa.field("participant", pa.dictionary(pa.int32(), pa.string())))

# Divisors rather than factors: x / 1000 is correctly rounded, x * 0.001 is not.
SECONDS_DIVISOR: dict[str, float] = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9, "dotnet_ticks": 1e7}


def time_seconds(time: np.ndarray, unit: str, origin_row: int | None) -> npt.NDArray[np.float64]:
    """Seconds, relative to row `origin_row` (None: as written). Integer times are subtracted as
    integers before the division, so 18-digit tick counts keep their 100 ns resolution."""
    if origin_row is not None:
        time = time - time[origin_row]
    divisor = SECONDS_DIVISOR[unit]
    return time / divisor if divisor != 1.0 else time.astype(np.float64, copy=False)


def orientation_degrees(
    fields: dict[str, ParsedField], rows: np.ndarray | slice, profile: FormatProfile
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed (yaw, pitch, roll) in degrees for the given rows (indices or a slice), yaw_offset_deg
    applied; unmapped pitch/roll are 0.0."""
    if profile.columns.uses_quaternion:
        yaw, pitch, roll = yaw_pitch_roll_from_quaternion(*(fields[c].values[rows] for c in ("qx", "qy", "qz", "qw")))
        return wrap180(np.add(yaw, profile.yaw_offset_deg, out=yaw), in_place=True), pitch, roll

    def degrees(name: str) -> np.ndarray:
        v = fields[name].values[rows]
        return np.degrees(v) if profile.angle_unit == "rad" else v

    # yaw is wrapped once, after the offset: wrapping is the costly part of this function
    yaw = wrap180(degrees("yaw") + profile.yaw_offset_deg, in_place=True)  # the sum is already a new array
    pitch, roll = (wrap180(degrees(n)) if n in fields else np.zeros(yaw.size) for n in ("pitch", "roll"))
    return yaw, pitch, roll


def _arrow(values: np.ndarray, dtype: type[np.generic], arrow_type: pa.DataType) -> pa.Array:
    """A numpy array as an Arrow array of its memory (as pa.array does, without its pandas import)."""
    values = np.ascontiguousarray(values, dtype=dtype)
    return pa.Array.from_buffers(arrow_type, values.size, [None, pa.py_buffer(values)])


def _participant_column(participant: str, n: int) -> pa.DictionaryArray:
    data = participant.encode()
    offsets = np.array([0, len(data)], dtype=np.int32)
    dictionary = pa.Array.from_buffers(pa.string(), 1, [None, pa.py_buffer(offsets), pa.py_buffer(data)])
    return pa.DictionaryArray.from_arrays(_arrow(np.zeros(n, dtype=np.int32), np.int32, pa.int32()), dictionary)


def _all_true(n: int) -> pa.Array:
    bits = np.full((n + 7) // 8, 0xFF, dtype=np.uint8)
    if n % 8:
        bits[-1] = (1 << n % 8) - 1  # the last byte's spare bits 0, as pa.repeat leaves them
    return pa.Array.from_buffers(pa.bool_(), n, [None, pa.py_buffer(bits)])


def samples_table(
    participant: str, seconds: np.ndarray, yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray, lines: np.ndarray
) -> pa.Table:
    """The samples of one file, each column the numpy array's memory. Built from buffers: pa.array and
    pa.scalar import pandas (0.7 s) on their first call, and the stage needs no pandas otherwise."""
    n = len(seconds)
    return pa.Table.from_arrays(
        [
            _participant_column(participant, n),
            _arrow(seconds, np.float64, pa.float64()),
            _arrow(yaw, np.float64, pa.float64()),
            _arrow(pitch, np.float64, pa.float64()),
            _arrow(roll, np.float64, pa.float64()),
            _all_true(n),
            _arrow(lines, np.int64, pa.int64()),
        ],
        schema=SAMPLES_TABLE_SCHEMA,
    )
