"""The --lockstep address: TCP HOST:PORT or a Unix socket, both carrying the same frames."""

from __future__ import annotations

import socket
import threading

import pytest

from messages import lockstep as ls
from messages import lockstep_address as la


@pytest.mark.parametrize("text, family, address", [
    ("127.0.0.1:41000", socket.AF_INET, ("127.0.0.1", 41000)),
    ("[::1]:41000", socket.AF_INET6, ("::1", 41000)),
    ("unix:@medusa-x", socket.AF_UNIX, "\0medusa-x"),
    ("unix:/tmp/medusa.sock", socket.AF_UNIX, "/tmp/medusa.sock"),
])
def test_parse_names_the_family_and_address(text, family, address):
    assert la.parse(text) == (family, address)


@pytest.mark.parametrize("text", ["", "41000", "127.0.0.1:", "127.0.0.1:port", "127.0.0.1:70000",
                                  "unix:", "unix:@"])
def test_a_bad_address_is_refused_by_name(text):
    with pytest.raises(ValueError, match="lockstep address"):
        la.parse(text)


@pytest.mark.skipif(not la.unix_supported(), reason="abstract Unix sockets are Linux's")
def test_frames_cross_an_abstract_unix_socket_both_ways():
    server, text = la.listen_unix()
    other, other_text = la.listen_unix()
    assert text != other_text  # every server has a name of its own
    other.close()
    got = {}

    def serve():
        conn, _ = server.accept()
        link = ls.FramedSocket(conn)
        got["hello"] = link.recv()
        link.send(ls.encode_bye())
        link.close()

    thread = threading.Thread(target=serve)
    thread.start()
    client = ls.FramedSocket(la.connect(text, timeout_s=5.0))
    client.send(ls.encode_hello(ls.Hello(7, 3, 50_000)))
    assert client.recv() is None  # BYE
    client.close()
    thread.join()
    server.close()
    assert got["hello"] == ls.Hello(7, 3, 50_000)
    with pytest.raises(OSError):
        la.connect(text, timeout_s=1.0)  # gone with its server
