"""The corrupting relay: rates as specified, independent of chunking, and clean when off."""
import numpy as np
import pytest

from arq_contracts.errors import UserError
from arq_contracts.hall_wire import SYNC
from arq_experiments.faults import ByteCorruption, CorruptingRelay


def _stream(n: int) -> bytes:
    return np.random.default_rng(5).integers(0, 256, n, dtype=np.uint8).tobytes()


def test_clean_relay_is_identity():
    data = _stream(10_000)
    assert CorruptingRelay(ByteCorruption(), seed=1)(data) == data


def test_rates_match_the_spec():
    data = bytes(200_000)  # zeros: every flip is visible as a set bit, every insert as extra length
    relay = CorruptingRelay(ByteCorruption(flip_prob=0.02), seed=3)
    out = relay(data)
    assert len(out) == len(data)
    flipped = sum(1 for b in out if b)
    assert flipped == relay.bits_flipped
    assert flipped / len(data) == pytest.approx(0.02, rel=0.05)
    assert all(bin(b).count("1") <= 1 for b in out)  # one bit per corrupted byte

    relay = CorruptingRelay(ByteCorruption(insert_prob=0.15, sync_prob=0.01), seed=4)
    out = relay(data)
    assert len(out) == len(data) + relay.bytes_inserted + 2 * relay.syncs_inserted
    assert relay.bytes_inserted / len(data) == pytest.approx(0.15, rel=0.03)
    assert out.count(SYNC) >= relay.syncs_inserted


def test_independent_of_chunking():
    data = _stream(5_000)
    spec = ByteCorruption(flip_prob=0.05, insert_prob=0.1, sync_prob=0.02)
    whole = CorruptingRelay(spec, seed=9)(data)
    relay = CorruptingRelay(spec, seed=9)
    pieces = b"".join(relay(data[i:i + 37]) for i in range(0, len(data), 37))
    assert pieces == whole


@pytest.mark.parametrize("bad", [-0.1, 1.0, float("nan"), float("inf")])
def test_bad_probability_is_a_user_error(bad):
    with pytest.raises(UserError, match="flip_prob"):
        ByteCorruption(flip_prob=bad)
