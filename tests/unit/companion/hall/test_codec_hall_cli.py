"""`arq-companion hall-decode`: JSON contract on a capture, and one-line errors on bad input."""
from __future__ import annotations

import json

import pytest

from companion.cli import main
from companion.hall.codec import encode_frame
from arq_contracts.types import HallFrame


def _frames(n):
    return [HallFrame(i, 1000 * i, (i % 1024, 500, 512, 1023)) for i in range(n)]


def test_json_contract(tmp_path, capsys):
    frames = _frames(5)
    raw = b"\x00\xff" + b"".join(encode_frame(f) for f in frames[:3]) + b"junk" + b"".join(encode_frame(f) for f in frames[3:]) + b"\xa5\x5a\x01"
    path = tmp_path / "capture.bin"
    path.write_bytes(raw)
    assert main(["hall-decode", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"frames", "bad_frames", "bytes_skipped"}
    assert out["frames"] == [{"seq": f.seq, "t_us": f.t_us, "adc": list(f.adc)} for f in frames]
    assert out["bad_frames"] == 0
    assert out["bytes_skipped"] == 2 + 4 + 3  # leading garbage, junk, the torn frame at the end


def test_human_output_reports_rate_and_gaps(tmp_path, capsys):
    frames = [f for f in _frames(11) if f.seq != 4]
    path = tmp_path / "c.bin"
    path.write_bytes(b"".join(encode_frame(f) for f in frames))
    assert main(["hall-decode", str(path)]) == 0
    text = capsys.readouterr().out
    assert "10 frames, 0 bad frames, 0 bytes skipped" in text
    assert "rate 1000.0 Hz" in text
    assert "1 missing" in text


def test_empty_file_is_not_an_error(tmp_path, capsys):
    path = tmp_path / "empty.bin"
    path.write_bytes(b"")
    assert main(["hall-decode", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"frames": [], "bad_frames": 0, "bytes_skipped": 0}


@pytest.mark.parametrize("kind", ["missing", "directory"])
def test_bad_file_gives_one_line_and_exit_2(tmp_path, capsys, kind):
    path = tmp_path / "nope.bin" if kind == "missing" else tmp_path
    assert main(["hall-decode", str(path), "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and "FILE" in lines[0] and str(path) in lines[0]
