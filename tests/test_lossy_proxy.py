"""The lossy-link proxy the attack and loss tests run through does what it says."""

from __future__ import annotations

import itertools
import socket

import pytest
from conftest import scale
from lossy_proxy import HOST, Impairment, LossyProxy


def _relay(up: Impairment, n: int, seed: int = 0) -> tuple[list[int], LossyProxy]:
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind((HOST, 0))
    server.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with server, client, LossyProxy(server.getsockname(), up=up, seed=seed) as proxy:
        for i in range(n):
            client.sendto(i.to_bytes(4, "big"), (HOST, proxy.port))
        got: list[int] = []
        server.settimeout(scale(1.0) + up.jitter_s * 2)  # quiet this long: all delivered
        while True:
            try:
                data, _ = server.recvfrom(16)
            except TimeoutError:
                break
            got.append(int.from_bytes(data, "big"))
    return got, proxy


def test_a_clean_proxy_relays_everything_in_order() -> None:
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind((HOST, 0))
    server.settimeout(scale(5.0))
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    got: list[int] = []
    with server, client, LossyProxy(server.getsockname()) as proxy:
        for start in range(0, 500, 50):  # in bursts, each taken before the next is sent
            for i in range(start, start + 50):
                client.sendto(i.to_bytes(4, "big"), (HOST, proxy.port))
            while len(got) < start + 50:
                got.append(int.from_bytes(server.recvfrom(16)[0], "big"))
    assert got == list(range(500))


def test_loss_duplicates_and_jitter_are_what_was_asked() -> None:
    got, proxy = _relay(Impairment(loss=0.2, jitter_s=0.02, duplicate=0.05), 2000, seed=3)
    stats = proxy.up.stats
    assert 0.15 < stats.dropped / stats.received < 0.25
    assert 0.02 < stats.duplicated / stats.received < 0.08
    assert len(got) == stats.delivered
    assert len(set(got)) < len(got)  # duplicates arrived
    assert any(b < a for a, b in itertools.pairwise(got))  # and some overtook others


def test_impairments_are_checked() -> None:
    with pytest.raises(ValueError, match="loss"):
        Impairment(loss=1.5)
