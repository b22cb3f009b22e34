"""Container HEALTHCHECK for `gazemimic robot --status-file PATH`:

    HEALTHCHECK --interval=10s CMD python -m gazemimic.runtime.health /tmp/gazemimic/status.json

Exit 0 while the loop has written a step within `--max-age` seconds (and has not stopped), 1 otherwise;
with `--require-robot`, also 1 while the robot is disconnected (the loop itself keeps running then). A
status stamped further in the future than `--max-age` (a clock that jumped, a file from elsewhere) says
nothing about the loop now: unhealthy too.
Standard library only, so the check itself costs almost nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time


def check(path: str, max_age_s: float = 3.0, require_robot: bool = False) -> tuple[bool, str]:
    try:
        with open(path, encoding="utf-8") as fh:
            status = json.load(fh)
    except (OSError, ValueError) as exc:
        return False, f"{path}: no status ({exc})"
    try:
        wall_time = float(status.get("wall_time"))
    except (TypeError, ValueError, AttributeError):
        wall_time = math.nan
    if not math.isfinite(wall_time):
        return False, f"{path}: no finite wall_time"
    age = time.time() - wall_time
    if status.get("stopped"):
        return False, f"loop stopped (step {status.get('step')})"
    if age > max_age_s:
        return False, f"last step {age:.1f} s ago (step {status.get('step')})"
    if age < -max_age_s:
        return False, f"last step stamped {-age:.1f} s in the future (step {status.get('step')}): the clock jumped?"
    if require_robot and not status.get("robot_connected"):
        return False, f"robot {status.get('robot')} disconnected (loop at step {status.get('step')})"
    return True, (
        f"ok: step {status.get('step')}, {age:.2f} s ago, state {status.get('state')}, "
        f"robot connected {status.get('robot_connected')}"
    )


def _max_age(text: str) -> float:
    """--max-age: seconds, finite and positive (NaN or inf would make every status healthy)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and 0 < value <= 86_400):
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds in (0, 86400]")
    return value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gazemimic.runtime.health", description=__doc__.splitlines()[0])
    ap.add_argument("status_file")
    ap.add_argument("--max-age", type=_max_age, default=3.0, help="seconds (default: %(default)s)")
    ap.add_argument("--require-robot", action="store_true", help="unhealthy while the robot is disconnected")
    args = ap.parse_args(argv)
    ok, message = check(args.status_file, args.max_age, args.require_robot)
    print(message)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
