"""free_udp_port: outside the ephemeral range, and a port in use is skipped, not returned."""
import random
import socket

from arq_experiments.demo import _PORT_HI, _PORT_LO, free_udp_port


def test_ports_are_outside_the_ephemeral_range_and_bindable():
    lo, hi = (int(v) for v in open("/proc/sys/net/ipv4/ip_local_port_range").read().split())
    for _ in range(20):
        port = free_udp_port()
        assert _PORT_LO <= port < _PORT_HI and not lo <= port <= hi
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", port))


def test_a_port_in_use_is_skipped():
    first = random.Random(7).randrange(_PORT_LO, _PORT_HI)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", first))
        assert free_udp_port(random.Random(7)) != first
