"""`SCHEME://HOST:PORT` endpoints on the runtime's command lines: the Kinect bridge's `--send udp://...`,
the listener's `--perception udp://...` and the robot's `--robot nao://...` are read by one parser.

Standard library only: the Kinect bridge imports it on a Windows PC that has nothing but its extra.
"""

from __future__ import annotations

from gazemimic.errors import GazemimicError

MAX_PORT = 65535


def parse_endpoint(
    spec: str,
    scheme: str,
    *,
    example: str,
    option: str = "",
    default_port: int | None = None,
    default_host: str | None = None,
    any_port: bool = False,
) -> tuple[str, int]:
    """`scheme://HOST:PORT` -> (HOST, PORT); an IPv6 HOST may be bracketed (`[::1]:5005`, brackets dropped).

    `default_port` stands in for a missing `:PORT`, `default_host` for an empty HOST (without them both are
    required); `any_port` admits port 0, a listener's "any free port". Errors are one GazemimicError line
    that names `option` (the command-line flag) and `spec`, with `example` where the form was wrong.
    """
    where = f"{option} {spec}" if option else spec
    usage = f"{where}: expected {scheme}://HOST:PORT, e.g. {example}"
    prefix = f"{scheme}://"
    if not spec.startswith(prefix):
        raise GazemimicError(usage)
    rest = spec[len(prefix) :]
    port: str | None
    if rest.startswith("[") and "]" in rest:
        close = rest.index("]")
        host, tail = rest[1:close], rest[close + 1 :]
        if tail and not tail.startswith(":"):
            raise GazemimicError(usage)
        port = tail[1:] if tail else None
    elif ":" in rest:
        host, _, port = rest.rpartition(":")  # the last colon: an unbracketed IPv6 HOST keeps its own
        host = host.strip("[]")
    else:
        host, port = rest, None
    if port is None:
        if default_port is None:
            raise GazemimicError(usage)
        port_n = default_port
    else:
        try:
            port_n = int(port)
        except ValueError:
            raise GazemimicError(f"{where}: the port must be a number ({scheme}://HOST:PORT)") from None
    low = 0 if any_port else 1
    if not low <= port_n <= MAX_PORT:
        raise GazemimicError(f"{where}: port {port_n} out of range {low}-{MAX_PORT} ({scheme}://HOST:PORT)")
    if not host:
        if default_host is None:
            raise GazemimicError(usage)
        host = default_host
    return host, port_n
