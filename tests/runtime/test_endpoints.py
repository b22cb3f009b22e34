"""One parser for the runtime's endpoints: the bridge's udp:// target, the listener's udp:// and the robot's nao://."""

from __future__ import annotations

import pytest

from gazemimic.errors import GazemimicError
from gazemimic.runtime.endpoints import parse_endpoint
from gazemimic.runtime.sources import listen_address


@pytest.mark.parametrize(
    "spec, want",
    [
        ("udp://robot-pc:5005", ("robot-pc", 5005)),
        ("udp://192.168.1.20:5005", ("192.168.1.20", 5005)),
        ("udp://[::1]:5005", ("::1", 5005)),
        ("udp://fe80::1:5005", ("fe80::1", 5005)),  # unbracketed IPv6: the last colon starts the port
    ],
)
def test_host_and_port(spec, want):
    assert parse_endpoint(spec, "udp", example="udp://ROBOT_PC:5005") == want


def test_defaults_stand_in_for_what_is_left_out():
    assert parse_endpoint("nao://nao.local", "nao", example="e", default_port=9559) == ("nao.local", 9559)
    assert parse_endpoint("nao://[fe80::2]", "nao", example="e", default_port=9559) == ("fe80::2", 9559)
    assert parse_endpoint("udp://:5005", "udp", example="e", default_host="127.0.0.1") == ("127.0.0.1", 5005)
    assert parse_endpoint("udp://localhost:0", "udp", example="e", any_port=True) == ("localhost", 0)


@pytest.mark.parametrize(
    "spec, kw, message",
    [
        ("tcp://robot:5005", {}, "robot:5005: expected udp://HOST:PORT, e.g. udp://EXAMPLE:1"),
        ("udp://robot", {}, "expected udp://HOST:PORT"),
        ("udp://:5005", {}, "expected udp://HOST:PORT"),
        ("udp://[::1]x", {}, "expected udp://HOST:PORT"),
        (
            "udp://robot:port",
            {"option": "--send"},
            "--send udp://robot:port: the port must be a number (udp://HOST:PORT)",
        ),
        ("udp://robot:99999", {}, "port 99999 out of range 1-65535 (udp://HOST:PORT)"),
        ("udp://robot:0", {}, "port 0 out of range 1-65535"),
        ("udp://robot:-1", {"any_port": True}, "port -1 out of range 0-65535"),
    ],
)
def test_errors_are_one_line_naming_the_flag_and_the_form(spec, kw, message):
    with pytest.raises(GazemimicError) as info:
        parse_endpoint(spec, "udp", example="udp://EXAMPLE:1", **kw)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_the_listener_binds_loopback_unless_told():
    assert listen_address("udp://127.0.0.1:5005", None) == ("127.0.0.1", 5005)
    assert listen_address("udp://localhost:0", None) == ("127.0.0.1", 0)
    assert listen_address("udp://[::1]:5005", None) == ("::1", 5005)
    assert listen_address("udp://:5005", None) == ("127.0.0.1", 5005)
    assert listen_address("udp://10.0.0.5:5005", "0.0.0.0") == ("0.0.0.0", 5005)
    with pytest.raises(GazemimicError, match="--bind 10.0.0.5"):
        listen_address("udp://10.0.0.5:5005", None)
    with pytest.raises(GazemimicError, match="--perception udp://host:x: the port must be a number"):
        listen_address("udp://host:x", None)
