"""What the stage says about each file: the rule names it counts drops under, the file's report, the
report json. The bottom of the package: the other modules state what happened to a file in these terms,
and one that cannot be used at all raises `Unusable` with its quarantine reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gazemimic.config import FormatProfile

# In the spec's order, which is also precedence: a row is counted under the first rule it fails.
RULES: tuple[str, ...] = (
    "overlong_line",
    "truncated_final_line",
    "unparseable",
    "outlier_timestamp",
    "duplicate_timestamp",
    "backwards_timestamp",
    "tracking_lost",
)


class Unusable(Exception):
    """A file that cannot be used at all; the message is the quarantine reason."""


@dataclass(frozen=True)
class DropExample:
    row: int
    rule: str
    field: str | None
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {"row": self.row, "rule": self.rule, "field": self.field, "reason": self.reason}


@dataclass
class FileReport:
    file: str
    participant: str
    status: str  # "ok" | "degraded" (kept, but lost more than max_drop_fraction) | "quarantined" | "skipped"
    reason: str | None
    rows_read: int
    rows_kept: int
    dropped: dict[str, int]
    examples: list[DropExample] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    # rows read from a file that was then quarantined whole (a logger restart, a second file of one
    # participant): not attributed to a rule, since they were not judged one by one (#27 case 20)
    rows_quarantined: int = 0
    sha256: str | None = None  # of the log's (decompressed) bytes, when they were read

    def __post_init__(self) -> None:
        # The accounting promise of the stage: nothing is dropped without being counted.
        if self.rows_kept + sum(self.dropped.values()) + self.rows_quarantined != self.rows_read:
            raise AssertionError(
                f"{self.file}: rows kept {self.rows_kept} + dropped {self.dropped} + quarantined "
                f"{self.rows_quarantined} != rows read {self.rows_read}"
            )

    @property
    def rows_dropped(self) -> int:
        return sum(self.dropped.values())

    @property
    def usable(self) -> bool:
        return self.status in ("ok", "degraded")

    def to_json(self) -> dict[str, Any]:
        return {
            "file": self.file,
            "participant": self.participant,
            "status": self.status,
            "reason": self.reason,
            "rows_read": self.rows_read,
            "rows_kept": self.rows_kept,
            "rows_quarantined": self.rows_quarantined,
            "dropped": dict(self.dropped),
            "examples": [e.to_json() for e in self.examples],
            "warnings": list(self.warnings),
            "sha256": self.sha256,
        }


def _no_drops() -> dict[str, int]:
    return dict.fromkeys(RULES, 0)


def quarantined_report(file: str, participant: str, reason: str, status: str = "quarantined") -> FileReport:
    return FileReport(file, participant, status, reason, 0, 0, _no_drops())


def totals(reports: Sequence[FileReport]) -> dict[str, Any]:
    dropped = _no_drops()
    for r in reports:
        for rule, n in r.dropped.items():
            dropped[rule] += n
    return {
        "files": len(reports),
        "ok": sum(r.status == "ok" for r in reports),
        "degraded": sum(r.status == "degraded" for r in reports),
        "quarantined": sum(r.status == "quarantined" for r in reports),
        "skipped": sum(r.status == "skipped" for r in reports),
        "rows_read": sum(r.rows_read for r in reports),
        "rows_kept": sum(r.rows_kept for r in reports),
        "rows_quarantined": sum(r.rows_quarantined for r in reports),
        "dropped": dropped,
    }


def build_report(input_dir: Path, profile: FormatProfile, reports: Sequence[FileReport]) -> dict[str, Any]:
    return {
        "input": str(input_dir),
        "profile": profile.model_dump(mode="json"),
        "files": [r.to_json() for r in reports],
        "totals": totals(reports),
        "quarantined": [r.file for r in reports if r.status == "quarantined"],
        "degraded": [r.file for r in reports if r.status == "degraded"],
        "skipped": [r.file for r in reports if r.status == "skipped"],
    }
