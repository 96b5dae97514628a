"""The per-trial progress lines of `arq-sim experiment collision` (collision.trial_progress, flight_progress)."""
from __future__ import annotations

from arq_experiments.collision import PAPER_LIKE, STRICT, Criterion, Flight, Hit, Trial, flight_progress, trial_progress


def _trial(seed, failed=(), reasons=(), reasons_strict=(), contact=True):
    failed = set(failed)
    return Trial(seed=seed, success=not any(c in failed for c in PAPER_LIKE) and not reasons,
                 reasons=list(reasons), success_strict=not any(c in failed for c in STRICT) and not reasons_strict,
                 reasons_strict=list(reasons_strict), criteria={c: c not in failed for c in PAPER_LIKE + STRICT},
                 contact_t_s=5.0 if contact else None)


def test_a_line_names_the_trial_both_verdicts_and_the_failed_criteria():
    t = _trial(3, failed=[Criterion.S4_ONE_CONTACT], reasons_strict=["S4 second wall contact"])
    assert trial_progress(3, 10, "arq", 2.0, -45.0, t, 4.06) == \
        "trial 3/10: arq 2 m/s -45 deg seed 3: success (paper-like), strict fail S4, 4.1 s"
    t = _trial(0, failed=[Criterion.P1_NO_FLOOR, Criterion.P4_HOVER, Criterion.S3_NO_FLOOR, Criterion.S5_RECOVERED],
               reasons=["P1 ...", "P4 ..."], reasons_strict=["S3 ...", "S5 ..."])
    assert trial_progress(1, 1, "quad", 3.5, 0.0, t, 12.0) == \
        "trial 1/1: quad 3.5 m/s 0 deg seed 0: fail P1, P4 (paper-like), strict fail S3, S5, 12.0 s"


def test_failures_without_a_criterion_say_why():
    t = _trial(2, failed=list(PAPER_LIKE + STRICT), reasons=["no wall contact"], reasons_strict=["no wall contact"],
               contact=False)
    assert trial_progress(1, 2, "arq", 2.0, 0.0, t, 9.0).endswith(
        "fail (no wall contact) (paper-like), strict fail (no wall contact), 9.0 s")
    # the companion failed but every strict criterion held: its reason is the verdict
    t = _trial(4, reasons_strict=["companion: link lost"])
    assert "strict fail (companion: link lost)" in trial_progress(1, 1, "arq", 2.0, 0.0, t, 1.0)


def test_a_flight_line_counts_its_hits():
    f = Flight(seed=1, hits_asked=10, ended_by="hit 3 failed: P1 touched the floor")
    f.hits = [Hit(k + 1, _trial(1, failed=[Criterion.S4_ONE_CONTACT] if k else [], reasons_strict=["S4"] if k else []),
                  approach_t_s=10.0 * k) for k in range(2)]
    f.hits.append(Hit(3, _trial(1, failed=[Criterion.P1_NO_FLOOR, Criterion.S3_NO_FLOOR], reasons=["P1"],
                                reasons_strict=["S3"]), approach_t_s=30.0))
    assert flight_progress(2, 3, "arq", 2.0, -45.0, f, 61.24) == \
        ("flight 2/3: arq 2 m/s -45 deg seed 1: 2/10 hits ok (paper-like), 1 strict, 3 flown "
         "(hit 3 failed: P1 touched the floor), 61.2 s")
