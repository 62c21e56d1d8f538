"""The report's simulations (4.4.1-4.4.3, the ch. 5 chatter, 7.4.1-7.4.4) on the ideal plant, with
assertions of what each one shows, in report mode and with the fixes."""

import math

import numpy as np
import pytest

from cosim.motion.ideal_plant import run_report_scenario
from cosim.motion.options import MotionOptions, apply_overrides

DT = 0.001
EPS_POS = 0.005


def _run(name, **overrides):
    return run_report_scenario(name, apply_overrides(MotionOptions(), overrides))


def _runs(values):
    out = [int(values[0])]
    for v in values[1:]:
        if v != out[-1]:
            out.append(int(v))
    return out


def _converged_at_end(r, target, v_tol=1e-9):
    assert abs(r["x"][-1] - target[0]) <= EPS_POS and abs(r["y"][-1] - target[1]) <= EPS_POS
    assert abs(r["vx"][-1]) < v_tol and abs(r["vy"][-1]) < v_tol


def test_4_4_1_cases_overshootflag_and_the_peak():
    r = _run("4.4.1")
    assert _runs(r["case_x"]) == [21, 3, 4, -1]
    braking = r["case_x"] == 4
    assert np.all(r["overshoot_x"][braking] == 1)
    _converged_at_end(r, (2.0, 0.0))
    # the peak: the first case-3 tick closes the velocity gap in one sample, (v_max - v) / T > a_max
    k = int(np.argmax(r["case_x"] == 3))
    assert r["ax"][k] == pytest.approx((1.0 - r["vx"][k]) / DT)
    assert r["ax"][k] > 1.5 and np.max(np.abs(r["ax_pb"])) == r["ax"][k]
    assert r["t"][k] == pytest.approx(1.0, abs=0.005)  # "on 1 second the case becomes three"
    clamped = _run("4.4.1", **{"planner.clamp_accel": True})
    assert np.max(np.abs(clamped["ax_pb"])) <= 1.0
    _converged_at_end(clamped, (2.0, 0.0))


def _sync_checks(r, start, target):
    b4 = (r["branch"] == 4) & (np.arange(len(r["t"])) >= start)
    assert b4.sum() > 500
    # synchronised: equal ETAs on both axes whenever neither is converged
    assert np.max(np.abs(r["eta_x"][b4] - r["eta_y"][b4])) <= 0.001 + 1e-12
    # final braking (both in case 4): both predicted stops (t + v / |a|) coincide
    brake = b4 & (r["case_x"] == 4) & (r["case_y"] == 4)
    assert brake.sum() > 100
    stop_x = r["t"][brake] + np.abs(r["vx"][brake] / r["ax"][brake])
    stop_y = r["t"][brake] + np.abs(r["vy"][brake] / r["ay"][brake])
    assert np.max(np.abs(stop_x - stop_y)) < 0.002
    # the end game is not synchronised: each axis enters "converged" at 5 mm on its own, so the
    # convergence times differ by the time each needs for the last 5 mm at its braking rate
    a_x, a_y = np.abs(r["ax"][brake][-1]), np.abs(r["ay"][brake][-1])
    lag = math.sqrt(2 * EPS_POS / a_y) - math.sqrt(2 * EPS_POS / a_x)
    later = r["branch"][start:]
    entered_x = np.argmax((later == 1) | (later == 2)) * DT
    entered_y = np.argmax((later == 1) | (later == 3)) * DT
    assert entered_x - entered_y == pytest.approx(lag, abs=0.003)
    _converged_at_end(r, target)


@pytest.mark.parametrize("clamp", [False, True])
def test_4_4_2_axes_synchronised_limits_respected_by_the_vector(clamp):
    r = _run("4.4.2", **{"planner.clamp_accel": clamp})
    _sync_checks(r, 0, (2.0, 1.0))
    b4 = r["branch"] == 4
    # a straight path: the position stays on the line from the start to the target
    dev = np.abs(r["x"][b4] * 1.0 - r["y"][b4] * 2.0) / math.sqrt(5.0)
    assert np.max(dev) < 1e-4
    # and the two axes cross 10 %, 3 % and 1 % of their distance in the same tick
    for frac in (0.1, 0.03, 0.01):
        kx = np.argmax(np.abs(2.0 - r["x"]) <= frac * 2.0)
        ky = np.argmax(np.abs(1.0 - r["y"]) <= frac * 1.0)
        assert abs(int(kx) - int(ky)) <= 1
    speed = np.hypot(r["vx"], r["vy"])
    assert np.max(speed) <= 1.0 + 1e-9
    assert np.max(np.abs(r["vx"])) < 0.95 and np.max(np.abs(r["vy"])) < 0.95  # neither alone at v_max
    smooth = b4 & (r["case_x"] != 3) & (r["case_y"] != 3)
    acc = np.hypot(r["ax_pb"][smooth], r["ay_pb"][smooth])
    assert np.max(acc) <= 1.0 + 1e-9 and np.max(np.abs(r["ax_pb"][smooth])) < 0.95
    # at the switches to case 3 a peak remains; the clamp bounds each axis, not the vector
    peaks = b4 & ((np.abs(r["ax_pb"]) > 1.0 + 1e-9) | (np.abs(r["ay_pb"]) > 1.0 + 1e-9))
    assert (peaks.sum() == 0) if clamp else (1 <= peaks.sum() <= 3)
    assert np.max(np.hypot(r["ax_pb"][b4], r["ay_pb"][b4])) > 1.0  # "there is still a peek"


def test_4_4_3_deviation_dips_x_velocity_and_the_parking_brake_amplifies():
    r = _run("4.4.3")
    k0 = int(round(1.5 / DT))
    assert r["vx"][k0 - 1] == pytest.approx(1.0)
    after = slice(k0, k0 + 300)
    assert np.min(r["vx"][after]) < 0.97  # the dip: x slows down so that y can catch up
    assert r["overshoot_x"][k0] == 3
    assert r["ax_pb"][k0] == pytest.approx(3.0 * r["ax"][k0]) and abs(r["ax_pb"][k0]) > 1.0
    _sync_checks(r, k0, (2.0, 0.0))


def test_5_chatter_and_its_fixes():
    def cruise(r):
        on = np.nonzero(r["case_x"] == 3)[0]
        return slice(on[0] + 50, np.nonzero(r["case_x"] == 4)[0][0] - 50)

    r = _run("5")
    c = cruise(r)
    switches = int(np.sum(np.diff(r["case_x"][c]) != 0))
    assert switches > 100 and set(np.unique(r["case_x"][c])) <= {3, 5, 21}
    assert np.max(np.abs(r["ax_pb"][c])) > 2.0  # flag 3: the parking brake triples the corrections
    hyst = _run("5", **{"planner.hysteresis": True})
    c = cruise(hyst)
    assert np.all(hyst["case_x"][c] == 3)  # the wider band keeps the cruise in case 3 ...
    assert np.any(hyst["overshoot_x"][c] == 3)  # ... but a correction above v_max still flags 3
    both = _run("5", **{"planner.hysteresis": True, "planner.no_cruise_overshoot": True,
                        "planner.clamp_accel": True})
    c = cruise(both)
    assert np.all(both["case_x"][c] == 3) and np.all(both["overshoot_x"][c] == 0)
    assert np.max(np.abs(both["ax_pb"][c])) <= 1.0
    _converged_at_end(both, (4.0, 0.0), v_tol=5 * 0.002)  # it stops the noisy velocity it sees


def test_7_4_1_no_error_no_control():
    r = _run("7.4.1")
    assert np.all(r["safety_factor"] == 1.0) and np.all(r["a_max"] == 1.0)
    np.testing.assert_array_equal(r["ax"], _run("4.4.1")["ax"])
    prev = np.concatenate([[-1], r["case_x"][:-1]])
    assert np.array_equal(r["roundmax_x"] == 5, np.isin(prev, (3, 5)))


@pytest.mark.parametrize("mode", ["report", "fixed"])
def test_7_4_2_error_drives_the_factor_to_its_minimum_and_back(mode):
    opts = MotionOptions.from_mode(mode)
    opts.traction.settle = False  # the closed-loop settle fix paces the descent; see its own test
    r = run_report_scenario("7.4.2", opts)
    sf = r["safety_factor"]
    err = r["err_x"] != 0
    on, off = np.nonzero(err)[0][[0, -1]]
    assert np.all(sf[: on + 1] == 1.0)
    assert np.all(sf[on + 5: off + 2] == pytest.approx(0.1))  # 0.9, 0.7, 0.3, then 0.1
    assert np.allclose(r["a_max"], sf * 1.0)
    hold = 0 if mode == "report" else MotionOptions.from_mode("fixed").traction.hold_ticks
    assert np.all(sf[off + 2: off + 2 + hold] == pytest.approx(0.1))
    back = off + 2 + hold + 2  # two positive corrections: 0.1 -> 0.55 -> 1
    assert np.all(sf[back:] == 1.0)
    assert 0.1 < sf[back - 2] < 1.0
    # with a_max = 0.1 the robot accelerates ten times slower during the error
    mid = slice(on + 10, off)
    assert np.max(np.abs(r["ax_pb"][mid])) <= 0.1 + 1e-12
    _converged_at_end(r, (2.0, 0.0))


def test_7_4_3_same_limit_on_both_axes():
    r = _run("7.4.3")
    err = np.nonzero(r["err_x"] != 0)[0]
    low = slice(err[0] + 5, err[-1])
    assert np.all(r["safety_factor"][low] == pytest.approx(0.1))
    b4 = (r["branch"][low] == 4) & (r["case_x"][low] != 3) & (r["case_y"][low] != 3)
    ax, ay, alpha = r["ax_pb"][low][b4], r["ay_pb"][low][b4], r["alpha"][low][b4]
    assert b4.sum() > 400
    assert np.allclose(np.hypot(ax, ay), 0.1)  # both axes share a_max = 0.1
    assert np.allclose(ax, 0.1 * np.cos(alpha)) and np.allclose(ay, 0.1 * np.sin(alpha))
    _converged_at_end(r, (2.0, 1.0))


def test_7_4_4_slip_while_cruising_is_ignored():
    r = _run("7.4.4")
    err = r["err_x"] != 0
    cruising = err & (r["case_x"] == 3)
    assert cruising.sum() > 400 and np.all(r["slip_x"][cruising] == 0)
    assert np.all(r["safety_factor"][cruising] == 1.0)
    braking = err & (r["case_x"] == 4)
    k = np.nonzero(braking)[0][0]
    assert r["safety_factor"][k + 1] < 1.0  # controlled as soon as case 3 is left
    assert np.min(r["safety_factor"][err]) == pytest.approx(0.1)
    _converged_at_end(r, (1.0, 0.0))


def test_report_figures_command_writes_pngs(tmp_path, capsys):
    from cosim.cli import main

    assert main(["report-figures", "--out", str(tmp_path), "--only", "4.4.1,7.4.2"]) == 0
    for name in ("sim_4_4_1.png", "sim_7_4_2.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert main(["report-figures", "--out", str(tmp_path), "--only", "9.9"]) == 2
    assert "9.9" in capsys.readouterr().err


def test_no_cruise_overshoot_holds_on_the_synchronised_path_too():
    # Two axes, noisy velocity: the synchronisation's bisection and the zeroed-axis branches also use
    # calculate_time; with the fix, a cruising axis (case 3) never raises an overshootflag.
    from cosim.motion.ideal_plant import Scenario, simulate

    for seed, target in ((3, (3.0, 0.5)), (6, (4.0, 1.5))):   # each raised flags before the fix
        sc = Scenario("sync-noise", target=target, v_max=1.0, velocity_noise=0.002, duration=6.0, seed=seed)
        r = simulate(sc, MotionOptions.from_mode("fixed"))
        assert np.any(r["bisect_iters"] > 0)                     # the bisection path was taken
        cruising = r["case_x"] == 3
        assert cruising.sum() > 100 and np.all(r["overshoot_x"][cruising] == 0)
        assert np.all(r["overshoot_y"][r["case_y"] == 3] == 0)
