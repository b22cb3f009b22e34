"""REP-155 persons: which body a voice belongs to. Pure (no cyclonedds): `Ros2Source` feeds it
`{persons}/tracked` and each tracked person's `body_id` / `voice_id`, and asks it for voice -> body.

A person's association lasts as long as the person is in the latest `{persons}/tracked` list: the
ids are latched (published once, on change), so there is no age to time them out by, and a person
who leaves takes both away at once. Bounded: at most `MAX_PERSONS` persons (those already tracked
first, so that their readers are not churned by a long list), ids checked against `ID_RE`.
"""

from __future__ import annotations

import re
from collections.abc import Callable

ID_RE = re.compile(r"^[A-Za-z0-9_]{1,64}$")  # a ROS4HRI id: it becomes part of topic and frame names
MAX_PERSONS = 8
FIELDS = ("body_id", "voice_id")

Count = Callable[[str, str], None]


def valid_ids(ids, limit: int, count: Count, what: str) -> list[str]:
    """The first `limit` ids of an IdsList (tracked bodies, voices, persons) that are ROS4HRI ids, each
    once; the rest counted as `<what>_ids_over_limit` and `bad_or_duplicate_<what>_ids`."""
    ids = list(ids[: limit + 1])
    if len(ids) > limit:
        count(f"{what}_ids_over_limit", "")
        ids = ids[:limit]
    good = [i for i in dict.fromkeys(ids) if isinstance(i, str) and ID_RE.match(i)]
    if len(good) != len(ids):
        count(f"bad_or_duplicate_{what}_ids", "")
    return good


class Persons:
    def __init__(self, count: Count, max_persons: int = MAX_PERSONS):
        self._count = count
        self.max_persons = max_persons
        self.tracked: list[str] = []
        self._ids: dict[str, dict[str, str]] = {}  # person -> {"body_id": ..., "voice_id": ...}

    def track(self, ids: list[str]) -> None:
        """The latest `{persons}/tracked` (already validated): who is kept, and whose ids go."""
        now = set(ids)
        kept = [p for p in self.tracked if p in now]
        kept += [p for p in ids if p not in set(kept)]
        if len(kept) > self.max_persons:
            self._count("persons_over_limit", f"{len(kept)} tracked persons")
            kept = kept[: self.max_persons]
        self.tracked = kept
        for gone in [p for p in self._ids if p not in set(kept)]:
            del self._ids[gone]

    def associate(self, person: str, field: str, value: str) -> None:
        """One `{persons}/<person>/<field>` message; an empty one (REP-155: none) clears it."""
        if person not in self.tracked:
            return  # a message that came in after its person left
        ids = self._ids.setdefault(person, {})
        if value and not ID_RE.match(value):
            self._count("bad_person_association", f"{person}/{field}: {value[:80]!r}")
            value = ""
        if value:
            ids[field] = value
        else:
            ids.pop(field, None)

    def body_of(self, person: str) -> str | None:
        return self._ids.get(person, {}).get("body_id")

    def person_of(self, body: str) -> str | None:
        """The tracked person whose body this is (the one tracked longest, if two claim it), or None."""
        return next((p for p in self.tracked if self._ids.get(p, {}).get("body_id") == body), None)

    def voice_bodies(self) -> dict[str, str]:
        """voice id -> body id, for the persons that have both; a voice two persons claim goes with
        the one tracked longest (the other is counted): a person manager's merge in flight."""
        out: dict[str, str] = {}
        for person in self.tracked:
            ids = self._ids.get(person, {})
            voice, body = ids.get("voice_id"), ids.get("body_id")
            if voice is None or body is None:
                continue
            if voice in out and out[voice] != body:
                self._count("voice_of_two_persons", f"{voice}: {out[voice]}, {body}")
                continue
            out[voice] = body
        return out
