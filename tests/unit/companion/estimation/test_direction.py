"""companion.estimation.direction: the contact-normal solve on synthetic Coulomb forces, and what the
project's dynamics say about it and about the wired (velocity-prior) estimate on oblique approaches."""
import math

import numpy as np
import pytest

from companion.estimation.direction import angle_rad, fuse_direction_flu, solve_normal_flu


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def sliding_force_dir(n, v, mu):
    """unit(-F) for a sliding Coulomb contact: n + mu unit(v_t)."""
    n, v = unit(n), np.asarray(v, float)
    vt = v - (v @ n) * n
    return unit(n + mu * unit(vt))


def random_case(rng, beta_lo_deg, beta_hi_deg):
    """A random normal n and a velocity at angle beta in [lo, hi] from it (so v.n > 0)."""
    n = unit(rng.normal(size=3))
    p = unit(np.cross(n, rng.normal(size=3)))
    beta = math.radians(rng.uniform(beta_lo_deg, beta_hi_deg))
    v = rng.uniform(0.5, 6.0) * (math.cos(beta) * n + math.sin(beta) * p)
    return n, v, beta


@pytest.mark.parametrize("mu", [0.3, 0.8])
def test_exact_recovery_with_the_true_mu(mu):
    rng = np.random.default_rng(1)
    phi = math.degrees(math.atan(mu))
    for _ in range(300):
        # Approaches up to 80 deg off the normal, both branches (closer and farther than atan(mu)),
        # except where they are ambiguous: farther than phi but with gamma = beta - phi < phi.
        lo, hi = (2.0, phi - 1.0) if rng.random() < 0.5 else (2 * phi + 1.0, 80.0)
        if lo >= hi:
            continue
        n, v, _ = random_case(rng, lo, hi)
        a = sliding_force_dir(n, v, mu)
        est = fuse_direction_flu(tuple(a), tuple(v), mu)
        assert math.degrees(angle_rad(est, n)) < 1e-6
        # The true normal is always one of the two candidates.
        c = solve_normal_flu(tuple(a), tuple(v), mu)
        assert min(math.degrees(angle_rad(x, n)) for x in (c.away, c.beyond) if x is not None) < 1e-6


def test_no_sliding_means_the_force_is_the_normal():
    n = unit((1.0, 0.2, -0.3))
    assert math.degrees(angle_rad(fuse_direction_flu(tuple(n), tuple(2.0 * n), 0.8), n)) < 1e-9
    # No velocity: nothing to resolve the friction with; the force direction is returned.
    assert fuse_direction_flu(tuple(n), (0.0, 0.0, 0.0), 0.8) == pytest.approx(tuple(n))


def test_overestimated_mu_errs_by_the_friction_angle_difference():
    # Approaches closer to the normal than atan(mu_true): the estimate stays on the right branch and is
    # rotated in the plane of n and v by exactly atan(mu_assumed) - atan(mu_true) (0.8 vs 0.3: 22 deg).
    rng = np.random.default_rng(2)
    mu_true, mu_assumed = 0.3, 0.8
    bound = math.atan(mu_assumed) - math.atan(mu_true)
    errs = []
    for _ in range(200):
        n, v, _ = random_case(rng, 2.0, math.degrees(math.atan(mu_true)) - 1.0)
        est = fuse_direction_flu(tuple(sliding_force_dir(n, v, mu_true)), tuple(v), mu_assumed)
        errs.append(angle_rad(est, n))
    assert max(errs) == pytest.approx(bound, abs=1e-9) and min(errs) == pytest.approx(bound, abs=1e-9)


def test_underestimated_mu_can_pick_the_wrong_branch():
    # True mu 0.8, assumed 0.3, approach within atan(0.8) - atan(0.3) = 22 deg of the normal: the force
    # is farther from v than the assumed friction angle, so only the "away" candidate exists and the
    # error is atan(0.8) + atan(0.3) = 55 deg. Assume the upper end of the surface's mu.
    rng = np.random.default_rng(3)
    mu_true, mu_assumed = 0.8, 0.3
    flip = math.atan(mu_true) + math.atan(mu_assumed)
    for _ in range(100):
        n, v, _ = random_case(rng, 2.0, math.degrees(math.atan(mu_true) - math.atan(mu_assumed)) - 1.0)
        est = fuse_direction_flu(tuple(sliding_force_dir(n, v, mu_true)), tuple(v), mu_assumed)
        assert angle_rad(est, n) == pytest.approx(flip, abs=1e-9)


def test_sector_constraint_and_facing_the_approach():
    mu = 0.8
    n = unit((1.0, 0.3, 0.0))
    v = 2.0 * unit((1.0, 0.5, 0.0))  # 10 deg off the normal: the "beyond" branch
    a = sliding_force_dir(n, v, mu)
    c = solve_normal_flu(tuple(a), tuple(v), mu)
    assert c.beyond is not None
    # Excluding the true candidate by a sector leaves the other one.
    est = fuse_direction_flu(tuple(a), tuple(v), mu, in_sector=lambda x: angle_rad(x, n) > 0.1)
    assert math.degrees(angle_rad(est, c.away)) < 1e-9
    # Nothing qualifies: the force direction itself.
    est = fuse_direction_flu(tuple(a), tuple(v), mu, in_sector=lambda x: False)
    assert est == pytest.approx(tuple(a))


def test_bad_input():
    with pytest.raises(ValueError, match="mu"):
        solve_normal_flu((1, 0, 0), (1, 0, 0), -0.1)
    with pytest.raises(ValueError, match="force_dir_flu"):
        solve_normal_flu((0, 0, 0), (1, 0, 0), 0.8)


# --- on the project's dynamics -------------------------------------------------------------------
def _load_benchmark():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[4] / "benchmarks" / "hall_pipeline.py"
    spec = importlib.util.spec_from_file_location("hall_pipeline_bench", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


hp = _load_benchmark()


@pytest.mark.parametrize("approach, yaw, pitch", [(10, 0, 0), (20, 20, 0), (30, 45, -30), (20, 15, 30)])
def test_oblique_approach_errors_on_the_dynamics(approach, yaw, pitch):
    r = hp.oblique_errors(2.0, yaw, pitch, approach, seed=approach + yaw + pitch, mu_assumed=0.8)
    assert r is not None
    # The wired estimate (velocity prior inside the Hall sector) is the approach direction: here it lies
    # inside the loaded arms' sector, so its error is the approach's angle off the normal (+-0.5 deg: the
    # body turns a little between the velocity sample and detection). It does not measure the normal.
    assert abs(r["velocity"] - approach) <= 0.5
    # The friction model holds while the cage slides: on the true contact force of the first frame in
    # contact and the pre-impact velocity the solve is within the 10 deg target (<= 6 deg over the
    # benchmark grid for approaches 10-30 deg at mu 0.8: below atan(0.8) = 38.7 deg, so the branch is
    # unambiguous). Not 0: the first frame is up to 1 ms into the contact, when rotation and arm
    # compression have begun to change the contact point's velocity.
    assert r["fused_TRUE_first"] < 10.0
