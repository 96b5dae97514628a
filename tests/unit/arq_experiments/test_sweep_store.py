"""The sweep's Parquet store: identity, atomic part files, reading back, compaction, the folder lock."""
from __future__ import annotations

import pyarrow.parquet as pq
import pytest

from arq_contracts.errors import UserError
from arq_experiments import sweep_store
from arq_experiments.collision import PAPER_LIKE, STRICT
from arq_experiments.grid import TrialSpec


def _row(spec: TrialSpec, version: str = "v1", **kw) -> dict:
    row = {**spec.coords(), "seed": spec.seed, "trial_id": sweep_store.sweep_key(spec, version),
           "grid_trial_id": spec.trial_id(), "code_version": version, "success": True, "success_strict": False,
           "criteria": {c.value: True for c in PAPER_LIKE + STRICT}, "pitch_range_deg": [-3.0, 12.5],
           "a_max_m_s2": 250.0, "wall_contacts": 1, "error": None, "wall_s": 2.5}
    row.update(kw)
    return row


def test_identity_is_coordinates_seed_and_code_version():
    a = TrialSpec("arq", 2.0, 0.0, 0)
    assert sweep_store.sweep_key(a, "v1") == sweep_store.sweep_key(TrialSpec("arq", 2.0, 0.0, 0), "v1")
    assert sweep_store.sweep_key(a, "v1") != sweep_store.sweep_key(a, "v2")
    assert sweep_store.sweep_key(a, "v1") != sweep_store.sweep_key(TrialSpec("arq", 2.0, 0.0, 1), "v1")
    assert sweep_store.sweep_key(a, "v1") != sweep_store.sweep_key(TrialSpec("arq", 2.0, 0.0, 0, yaw_deg=5.0), "v1")
    v = sweep_store.code_version()
    assert v.startswith("0.") and "+src." in v and v == sweep_store.code_version()


def test_part_files_are_atomic_and_read_back_with_every_field(tmp_path):
    specs = [TrialSpec("arq", 2.0, p, 0, params=(("k_l_N_m", 3000.0),)) for p in (0.0, 15.0)]
    rows = [_row(s) for s in specs]
    rows[1]["new_field_from_a_later_trial_detail"] = {"a": 1}
    path = sweep_store.write_part(tmp_path, rows)
    assert path.name.startswith("part-") and path.suffix == ".parquet"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temp file left beside it
    back = {r["trial_id"]: r for r in sweep_store.iter_rows(tmp_path)}
    r0 = back[rows[0]["trial_id"]]
    assert r0["criteria"] == rows[0]["criteria"] and r0["pitch_range_deg"] == [-3.0, 12.5]
    assert r0["param_k_l_N_m"] == 3000.0 and r0["params"] == '{"k_l_N_m": 3000.0}'
    assert r0["finished_utc"] is not None and r0["success"] is True and r0["wall_contacts"] == 1
    assert back[rows[1]["trial_id"]]["new_field_from_a_later_trial_detail"] == '{"a": 1}'
    assert sweep_store.finished_ids(tmp_path) == {r["trial_id"] for r in rows}


def test_an_error_row_has_nulls_for_the_trial_fields(tmp_path):
    spec = TrialSpec("quad", 2.0, 0.0, 3)
    sweep_store.write_part(tmp_path, [{**spec.coords(), "seed": 3, "trial_id": "e1", "error": "RuntimeError: x"}])
    (r,) = sweep_store.iter_rows(tmp_path)
    assert r["error"] == "RuntimeError: x" and r["success"] is None and r["criteria"] is None


def test_temps_are_ignored_by_readers_and_removed(tmp_path):
    sweep_store.write_part(tmp_path, [_row(TrialSpec("arq", 2.0, 0.0, 0))])
    (tmp_path / ".part-x.parquet.123.tmp").write_bytes(b"PAR1 torn")  # what a kill -9 mid-write leaves
    assert len(sweep_store.finished_ids(tmp_path)) == 1
    assert sweep_store.remove_stale_temps(tmp_path) == 1 and not list(tmp_path.glob(".*.tmp"))


def test_compaction_keeps_one_row_per_trial(tmp_path):
    specs = [TrialSpec("arq", 2.0, 0.0, k) for k in range(5)]
    for s in specs:
        sweep_store.write_part(tmp_path, [_row(s)])
    sweep_store.write_part(tmp_path, [_row(specs[0], a_max_m_s2=999.0)])  # a duplicate, written later
    assert sweep_store.compact(tmp_path, over=10) is None  # few files: nothing to do
    merged = sweep_store.compact(tmp_path, over=2)
    assert sweep_store.part_files(tmp_path) == [merged]
    rows = pq.read_table(merged).to_pylist()
    assert sorted(r["trial_id"] for r in rows) == sorted(sweep_store.sweep_key(s, "v1") for s in specs)
    assert next(r for r in rows if r["seed"] == 0)["a_max_m_s2"] == 250.0  # the first written wins


def test_one_driver_per_folder(tmp_path):
    with sweep_store.FolderLock(tmp_path):
        with pytest.raises(UserError, match="in use by another arq-sim sweep"):
            with sweep_store.FolderLock(tmp_path):
                pass
    with sweep_store.FolderLock(tmp_path):  # released
        pass


def test_an_empty_folder_has_no_results(tmp_path):
    assert sweep_store.finished_ids(tmp_path) == set()
    with pytest.raises(UserError, match="no sweep results"):
        sweep_store.trials_relation(tmp_path)
