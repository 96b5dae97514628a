"""PX4's ULog files, read with pyulog: one topic as numpy arrays, time in seconds of PX4's clock.

In lockstep PX4's clock is our simulation clock (HIL_SENSOR time stamps), so `t_s` here is the
World's `t_s`. PX4 SITL logs from boot until the first disarm (SDLOG_MODE 1).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from arq_contracts.errors import UserError


def read_topic(path: str | Path, topic: str, fields: tuple[str, ...] = (), instance: int = 0) -> dict[str, np.ndarray]:
    """{"t_s": timestamps [s], field: values} of `topic` (all fields when `fields` is empty)."""
    from pyulog import ULog

    try:
        log = ULog(str(path), [topic])
    except (OSError, ValueError, IndexError) as exc:
        raise UserError(f"ULog {str(path)!r}: cannot read ({exc})")
    for d in log.data_list:
        if d.name == topic and d.multi_id == instance:
            keys = fields or tuple(k for k in d.data if k != "timestamp")
            missing = [k for k in keys if k not in d.data]
            if missing:
                raise UserError(f"ULog {str(path)!r}: topic {topic} has no field(s) {missing}")
            out = {"t_s": d.data["timestamp"].astype(float) * 1e-6}
            out.update({k: np.asarray(d.data[k]) for k in keys})
            return out
    raise UserError(f"ULog {str(path)!r} has no topic {topic!r} (instance {instance})")
