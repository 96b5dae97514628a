"""serve's PartnerLatch: whom a UDP link answers (the socket-free policy; tests/e2e/test_serve_partner.py
runs it on real sockets)."""
from __future__ import annotations

from sim_bridge.serve import MAX_STRANGERS, PARTNER_TIMEOUT_S, PartnerLatch

CONFIGURED = ("127.0.0.1", 14540)
CLIENT = ("127.0.0.1", 40001)
STRANGER = ("127.0.0.1", 40002)


def test_garbage_never_latches_and_the_first_valid_sender_does():
    latch = PartnerLatch(CONFIGURED)
    assert latch.admit(STRANGER, 0.0) and latch.handled(STRANGER, 0, 0.0) is None  # garbage
    assert latch.remote == CONFIGURED and latch.partner is None
    assert latch.handled(CLIENT, 1, 0.1) == "partner udp://127.0.0.1:40001"
    assert latch.remote == CLIENT == latch.partner
    for t in (0.2, 0.3):
        assert latch.admit(STRANGER, t) and latch.handled(STRANGER, 0, t) is None
    assert latch.remote == CLIENT


def test_a_valid_stranger_is_handled_and_logged_once_without_signing():
    latch = PartnerLatch(CONFIGURED)
    latch.handled(CLIENT, 1, 0.0)
    assert latch.admit(STRANGER, 0.5)
    note = latch.handled(STRANGER, 2, 0.5)
    assert "udp://127.0.0.1:40002, not the partner udp://127.0.0.1:40001: handled" in note
    assert latch.admit(STRANGER, 0.6) and latch.handled(STRANGER, 1, 0.6) is None  # logged once
    assert latch.remote == CLIENT and latch.strangers[STRANGER] == 2


def test_with_signing_a_stranger_is_dropped_while_the_partner_is_alive():
    latch = PartnerLatch(CONFIGURED, signing=True)
    assert latch.admit(CLIENT, 0.0)
    latch.handled(CLIENT, 1, 0.0)
    assert not latch.admit(STRANGER, 1.0)
    assert "(signing on)" in latch.dropped_note(STRANGER)
    assert not latch.admit(STRANGER, 1.1) and latch.dropped_note(STRANGER) is None
    assert latch.strangers_dropped == 2 and latch.remote == CLIENT


def test_like_px4_the_first_partner_is_kept_for_good():
    assert PARTNER_TIMEOUT_S == float("inf")
    latch = PartnerLatch(CONFIGURED)
    latch.handled(CLIENT, 1, 0.0)
    latch.handled(STRANGER, 1, 3600.0)  # an hour of silence later: handled, but not the partner
    assert latch.remote == CLIENT


def test_with_a_finite_timeout_a_silent_partner_is_replaced_by_a_valid_sender_only():
    for signing in (False, True):
        latch = PartnerLatch(CONFIGURED, signing=signing, timeout_s=5.0)
        latch.handled(CLIENT, 1, 0.0)
        later = 5.0 + 0.1
        assert latch.admit(STRANGER, later)  # the link is open again
        assert latch.handled(STRANGER, 0, later) is None and latch.remote == CLIENT  # garbage: still not
        note = latch.handled(STRANGER, 1, later)
        assert note.startswith("partner udp://127.0.0.1:40002 (replaces udp://127.0.0.1:40001")
        assert latch.remote == STRANGER


def test_the_partner_talking_keeps_the_link_closed():
    latch = PartnerLatch(CONFIGURED, timeout_s=5.0)
    for k in range(20):
        latch.handled(CLIENT, 1, k * 1.0)  # keeps talking
    t = 19.0 + 5.0 - 0.5
    latch.handled(STRANGER, 1, t)
    assert latch.remote == CLIENT


def test_strangers_are_remembered_up_to_a_bound():
    latch = PartnerLatch(CONFIGURED)
    latch.handled(CLIENT, 1, 0.0)
    notes = [latch.handled(("127.0.0.1", 50000 + k), 1, 0.1) for k in range(MAX_STRANGERS + 50)]
    assert len(latch.strangers) == MAX_STRANGERS and all(notes[:MAX_STRANGERS + 1])
    assert not any(notes[MAX_STRANGERS + 1:])  # a flood of spoofed ports cannot flood the log
