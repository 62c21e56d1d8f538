"""The closed-loop master on the real FMUs: the MCAP log it writes (counts, order, schemas, metadata),
the log against what the loop computed, determinism, robustness (Ctrl-C, exceptions, FMU errors, bad
parameters), physics of a few short closed-loop scenarios, the example scripts, and flat memory.

Every run here is short (0.5..3.5 s simulated, about 0.2..0.3 s wall per simulated second).
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from cosim.api import Simulation, Summary, load_scenario, override
from cosim.errors import CosimError
from cosim.logging.reader import log_summary, read_messages, read_topics_arrays
from cosim.logging.topics import TOPICS
from cosim.logging.writer import EPOCH_NS

ROOT = Path(__file__).resolve().parent.parent
TICK_NS = 1_000_000
#: Topics with one message per 1 ms tick.
KHZ_TOPICS = ["/plant/truth", "/plant/wheels", "/motors", "/sensors/encoders", "/sensors/accelerometer",
              "/planner", "/parking_brake", "/phimaker", "/traction", "/control", "/observer"]


def scenario(name: str, *sets: str):
    return override(load_scenario(name), list(sets))


def raw_messages(path) -> list[tuple[str, int, int, bytes]]:
    """(topic, log_time, publish_time, data) of every message, in the order they are in the file."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        return [(ch.topic, m.log_time, m.publish_time, bytes(m.data))
                for _, ch, m in reader.iter_messages(log_time_order=False)]


def runs(values) -> list:
    """Run-length compressed sequence: [21, 21, 3, 3, 4] -> [21, 3, 4]."""
    out = []
    for v in values:
        if not out or out[-1] != v:
            out.append(v)
    return out


# ---------------------------------------------------------------------------------------------------
# One 1 s run of the default scenario (wet-patch: target at 0 s, surface change at 0.5 s), recorded
# tick by tick with on_tick, shared by the log-content tests.

DURATION_S = 1.0
N_TICKS = round(DURATION_S * 1000)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, fmus):
    path = tmp_path_factory.mktemp("master") / "wet-patch.mcap"
    sc = scenario("wet-patch", f"duration={DURATION_S}")
    ticks = []

    def on_tick(s):
        # copy the numbers now: the estimate and planner objects may be reused by their producers
        est, po = s.estimate, s.planner
        ticks.append({
            "k": s.k, "t_ns": s.t_ns, "plant": dict(s.plant),
            "est": (est.x, est.y, est.phi, est.vx, est.vy, est.phidot),
            "po": (po.ax, po.ay, po.case_x, po.case_y, po.overshoot_x, po.overshoot_y, po.eta),
            "a_ref": tuple(s.a_ref), "U": list(s.U)})

    sim = Simulation(sc, path, fmu_paths=fmus)
    summary = sim.run(on_tick=on_tick)
    return {"path": path, "summary": summary, "ticks": ticks, "scenario": sc, "sim": sim}


def test_run_completes_and_summary_is_consistent(recorded):
    s = recorded["summary"]
    assert isinstance(s, Summary)
    assert s.error is None and s.completed
    assert s.sim_time_s == pytest.approx(DURATION_S)
    assert len(recorded["ticks"]) == N_TICKS
    assert [t["k"] for t in recorded["ticks"]] == list(range(N_TICKS))
    assert [t["t_ns"] for t in recorded["ticks"]] == [k * TICK_NS for k in range(N_TICKS)]
    # the summary's peak slip is the largest |slip| the plant reported, as logged
    wheels = read_topics_arrays(recorded["path"], ["/plant/wheels"])["/plant/wheels"]
    assert s.peak_wheel_slip == pytest.approx(np.abs(wheels["slip"]).max(), rel=0, abs=0)
    # the FMU instances are freed at the end of the run
    sim = recorded["sim"]
    assert all(f._c is None for f in (sim.plant, *sim.motors))


def test_message_counts_per_topic(recorded):
    summary = log_summary(recorded["path"])
    counts = {t.topic: t.count for t in summary.topics}
    # every block of the data flow has its topic
    assert set(counts) == set(TOPICS)
    for topic in KHZ_TOPICS:
        assert counts[topic] == N_TICKS, topic
    assert counts["/tf"] == 2 * N_TICKS
    arrays = read_topics_arrays(recorded["path"], KHZ_TOPICS + ["/tf", "/sensors/vision", "/scene"])
    for topic in KHZ_TOPICS:  # exactly one message at each tick
        assert np.array_equal(arrays[topic]["t_ns"], np.arange(N_TICKS) * TICK_NS), topic
    tf = arrays["/tf"]
    assert np.array_equal(tf["t_ns"], np.repeat(np.arange(N_TICKS) * TICK_NS, 2))
    assert list(tf["child_frame_id"][:2]) == ["robot", "robot_estimate"]
    assert set(tf["child_frame_id"][0::2]) == {"robot"} and set(tf["child_frame_id"][1::2]) == {"robot_estimate"}

    # vision: frames taken on the 30 Hz grid, delivered 70 ms later, a few dropped (5 %)
    vis = arrays["/sensors/vision"]
    period_ns, latency_ns = round(1e9 / 30), 70_000_000
    taken_ns = np.round(vis["t_taken"] * 1e9).astype(np.int64)
    n_frames = (N_TICKS - 1) * TICK_NS - latency_ns
    n_frames = n_frames // period_ns + 1  # frames whose arrival falls inside the run
    assert 0.8 * n_frames <= len(vis["t"]) <= n_frames
    assert np.all(taken_ns % period_ns <= TICK_NS)  # taken at the first tick on the 30 Hz grid
    assert np.all(np.diff(taken_ns) > 0)
    arrival = vis["t_ns"] - taken_ns
    assert np.all((arrival >= latency_ns) & (arrival < latency_ns + TICK_NS))
    assert np.allclose(vis["latency"], 0.070)

    # /scene at ~10 Hz: first at 0 s, then at most 100 ms apart
    scene = arrays["/scene"]["t_ns"]
    assert scene[0] == 0
    assert 9 <= len(scene) <= 12
    assert np.all(np.diff(scene) <= 100 * TICK_NS)


def test_time_order_and_timestamps(recorded):
    msgs = raw_messages(recorded["path"])
    log_times = [m[1] for m in msgs]
    assert all(a <= b for a, b in zip(log_times, log_times[1:])), "messages are not in time order"
    assert all(m[1] == m[2] for m in msgs), "publish_time differs from log_time"
    assert log_times[0] == EPOCH_NS and log_times[-1] == EPOCH_NS + (N_TICKS - 1) * TICK_NS


def test_schema_names_and_encodings(recorded):
    with open(recorded["path"], "rb") as f:
        summary = make_reader(f).get_summary()
    by_topic = {ch.topic: (ch, summary.schemas[ch.schema_id]) for ch in summary.channels.values()}
    assert set(by_topic) == set(TOPICS)
    foxglove = {"/tf": "foxglove.FrameTransform", "/scene": "foxglove.SceneUpdate", "/events": "foxglove.Log"}
    for topic, (channel, schema) in by_topic.items():
        if topic in foxglove:  # the SDK's typed (Protobuf) schemas
            assert (channel.message_encoding, schema.encoding) == ("protobuf", "protobuf"), topic
            assert schema.name == foxglove[topic]
            assert schema.data == TOPICS[topic].foxglove_type.get_schema().data
        else:
            assert (channel.message_encoding, schema.encoding) == ("json", "jsonschema"), topic
            assert schema.name.startswith("turtle.") and schema.name == TOPICS[topic].schema_name
            js = json.loads(schema.data)
            assert js["type"] == "object"
            assert set(js["properties"]) == set(TOPICS[topic].field_names())


def test_every_logged_payload_matches_its_json_schema(recorded):
    from cosim.logging.writer import validate_payload

    seen = set()
    for topic, _, payload in read_messages(recorded["path"]):
        validate_payload(topic, payload)  # raises CosimError naming topic.field
        seen.add(topic)
    assert seen == set(TOPICS)


def test_metadata(recorded, fmus):
    from cosim.fmu.build import fmu_hashes

    md = log_summary(recorded["path"]).metadata
    sc = recorded["scenario"]
    assert md["scenario"]["name"] == "wet-patch"
    assert json.loads(md["scenario"]["toml"]) == json.loads(json.dumps(sc.to_dict()))
    assert md["run"]["seed"] == "1"
    assert float(md["run"]["duration_s"]) == DURATION_S
    assert float(md["parameters.plant"]["m"]) == 30.0
    assert float(md["parameters.motor"]["gear_ratio"]) == 12.0
    assert md["parameters.motion"]["mode"] == "fixed"
    assert md["fmu_hashes"] == fmu_hashes()
    assert {"DCMotor", "TurtlePlant"} <= set(md["fmu_hashes"])
    assert all(len(h) == 64 for h in md["fmu_hashes"].values())


def test_logged_values_match_what_the_master_computed(recorded):
    a = read_topics_arrays(recorded["path"], ["/plant/truth", "/plant/wheels", "/planner", "/parking_brake",
                                              "/phimaker", "/control", "/observer", "/motors", "/tf"])
    ticks = recorded["ticks"]
    col = lambda topic, name: a[topic][name]  # noqa: E731
    # JSON floats round-trip exactly: compare with ==, not approximately
    for name in ("x", "y", "phi", "vx", "vy", "phidot", "ax", "ay", "phiddot"):
        assert np.array_equal(col("/plant/truth", name), [t["plant"][name] for t in ticks]), name
    for i, key in enumerate(("w", "slip", "F", "N", "angle")):
        logged = col("/plant/wheels", key)
        want = [[t["plant"][f"wheel[{j}].{key}"] for j in (1, 2, 3)] for t in ticks]
        assert np.array_equal(logged, want), key
    for i, name in enumerate(("ax", "ay", "case_x", "case_y", "overshoot_x", "overshoot_y", "eta")):
        want = [t["po"][i] for t in ticks]
        assert np.array_equal(col("/planner", name).astype(float), np.array(want, dtype=float)), name
    assert np.array_equal(col("/parking_brake", "ax"), [t["a_ref"][0] for t in ticks])
    assert np.array_equal(col("/parking_brake", "ay"), [t["a_ref"][1] for t in ticks])
    assert np.array_equal(col("/phimaker", "phiddot"), [t["a_ref"][2] for t in ticks])
    U = np.array([t["U"] for t in ticks])
    assert np.array_equal(col("/control", "U"), U)
    # /motors at t_k holds the motors after the step that ends at t_k, and the voltage held over it
    assert np.array_equal(col("/motors", "U_cmd")[1:], U[:-1])
    assert np.array_equal(col("/motors", "U_cmd")[0], [0.0, 0.0, 0.0])
    for i, name in enumerate(("x", "y", "phi", "vx", "vy", "phidot")):
        assert np.array_equal(col("/observer", name), [t["est"][i] for t in ticks]), name
    tf = a["/tf"]
    robot = tf["child_frame_id"] == "robot"
    assert np.array_equal(tf["translation.x"][robot], [t["plant"]["x"] for t in ticks])
    assert np.array_equal(tf["translation.y"][robot], [t["plant"]["y"] for t in ticks])
    yaw = 2 * np.arctan2(tf["rotation.z"][robot], tf["rotation.w"][robot])
    assert np.allclose(np.angle(np.exp(1j * (yaw - col("/plant/truth", "phi")))), 0, atol=1e-12)
    # the voltages stay within the amplifier's range
    assert np.all(np.abs(U) <= 24.0 + 1e-9)


def test_events_record_the_scenario(recorded):
    ev = [(t, p) for _, t, p in read_messages(recorded["path"], ["/events"])]
    texts = [p["message"] for _, p in ev]
    assert texts[0].startswith("run start: wet-patch")
    surf = [(t, p["message"]) for t, p in ev if p["message"].startswith("surface")]
    assert surf and surf[0][0] == 500 * TICK_NS and "0.3" in surf[0][1]
    assert texts[-1].startswith("run end at 1.000 s") and ev[-1][1]["level"] == 2
    # the manipulator's change is in the plant's input from that tick on
    mu = read_topics_arrays(recorded["path"], ["/plant/wheels"])["/plant/wheels"]["mu_scale"]
    assert np.all(mu[:500] == 1.0) and np.all(mu[500:900] == [0.3, 0.3, 1.0]) and np.all(mu[900:] == 1.0)
    assert [t for t, m in surf] == [500 * TICK_NS, 900 * TICK_NS]


# ---------------------------------------------------------------------------------------------------
# Determinism


def test_same_seed_gives_identical_payloads_and_other_seed_differs(tmp_path, fmus):
    paths = {}
    for label, seed in (("a", 4), ("b", 4), ("c", 5)):
        paths[label] = tmp_path / f"{label}.mcap"
        s = Simulation(scenario("x-move", "duration=0.5", f"seed={seed}"), paths[label], fmu_paths=fmus).run()
        assert s.completed
    a, b, c = (raw_messages(paths[k]) for k in "abc")
    assert len(a) > 6000
    assert [(t, lt, d) for t, lt, _, d in a] == [(t, lt, d) for t, lt, _, d in b]
    assert log_summary(paths["a"]).metadata == log_summary(paths["b"]).metadata
    # another seed: other sensor noise, so other vision samples and another closed-loop trajectory
    vis = lambda m: [d for t, _, _, d in m if t == "/sensors/vision"]  # noqa: E731
    assert vis(a) != vis(c)
    truth = lambda m: [d for t, _, _, d in m if t == "/plant/truth"]  # noqa: E731
    assert truth(a)[0] == truth(c)[0] and truth(a) != truth(c)


# ---------------------------------------------------------------------------------------------------
# Robustness


def _khz_counts(path) -> dict[str, int]:
    return {t.topic: t.count for t in log_summary(path).topics if t.topic in KHZ_TOPICS}


def test_ctrl_c_leaves_a_finalized_log_up_to_that_tick(tmp_path, fmus):
    path = tmp_path / "interrupted.mcap"
    sim = Simulation(scenario("x-move", "duration=1.0"), path, fmu_paths=fmus)

    def on_tick(s):
        if s.k == 300:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sim.run(on_tick=on_tick)
    # the tick at which Ctrl-C came was logged before the callback ran: ticks 0..300
    assert set(_khz_counts(path).values()) == {301}
    truth = read_topics_arrays(path, ["/plant/truth"])["/plant/truth"]
    assert truth["t_ns"][-1] == 300 * TICK_NS and np.all(np.isfinite(truth["x"]))
    last = list(read_messages(path, ["/events"]))[-1]
    assert last[1] == 300 * TICK_NS and last[2]["level"] == 4 and "interrupted" in last[2]["message"]
    assert all(f._c is None for f in (sim.plant, *sim.motors))


def test_exception_in_callback_leaves_a_finalized_log(tmp_path, fmus):
    path = tmp_path / "boom.mcap"

    def on_tick(s):
        if s.k == 120:
            raise RuntimeError("boom at tick 120")

    with pytest.raises(RuntimeError, match="boom"):
        Simulation(scenario("x-move", "duration=1.0"), path, fmu_paths=fmus).run(on_tick=on_tick)
    assert set(_khz_counts(path).values()) == {121}
    last = list(read_messages(path, ["/events"]))[-1][2]
    assert last["level"] == 4 and "RuntimeError: boom at tick 120" in last["message"]


@pytest.mark.parametrize("poke, fmu_text", [
    (lambda sim: setattr(sim.inputs, "force", (math.nan, 0.0, 0.0)), "F_ext[1] = nan is not a finite number"),
    (lambda sim: sim.inputs.mu_scale.__setitem__(1, -1.0), "wheel[2].mu_scale"),
], ids=["nan-force", "negative-mu-scale"])
def test_fmu_error_mid_run_ends_the_run_with_the_fmus_message(tmp_path, fmus, poke, fmu_text):
    path = tmp_path / "fmu-error.mcap"
    sim = Simulation(scenario("x-move", "duration=1.0"), path, fmu_paths=fmus)

    def on_tick(s):
        if s.k == 200:
            poke(sim)

    summary = sim.run(on_tick=on_tick)
    assert not summary.completed
    assert summary.error is not None and fmu_text in summary.error
    assert "plant (TurtlePlant)" in summary.error and "fmi2Error" in summary.error
    assert summary.sim_time_s == pytest.approx(0.2)
    # readable, finalized log: ticks 0..200 and an error event carrying the FMU's message
    assert set(_khz_counts(path).values()) == {201}
    last = list(read_messages(path, ["/events"]))[-1][2]
    assert last["level"] == 4 and fmu_text in last["message"]
    assert all(f._c is None for f in (sim.plant, *sim.motors))


@pytest.mark.parametrize("setting, named", [
    ("plant.bogus=1", "plant.bogus"),
    ("motor.bogus=1", "motor.bogus"),
    ("control.bogus=1", "bogus"),
    ("sensors.bogus=1", "bogus"),
    ("estimator.kind=kalman", "estimator.kind"),
    ("robot.robot_id=9", "robot.robot_id"),
    ("robot.robot_id=abc", "robot.robot_id"),
    ("planner.a_max=fast", "planner.a_max"),
    ("control.zeta=abc", "control.zeta"),
    ("plant.m=heavy", "plant.m"),
    ("traction.enabled=maybe", "traction.enabled"),
    ("plant.m=-1", "plant.m"),
    ("motor.R=0", "motor.R"),
    ("sensors.vision.rate_hz=0", "sensors.vision.rate_hz"),
    ("sensors.vision.bogus=1", "sensors.vision.bogus"),
])
def test_bad_parameters_raise_cosim_error_naming_the_field_before_running(tmp_path, fmus, setting, named):
    path = tmp_path / "never.mcap"
    with pytest.raises(CosimError, match=named.replace(".", r"\.").replace("[", r"\[")):
        Simulation(scenario("x-move", "duration=0.5", setting), path, fmu_paths=fmus)
    assert not path.exists()


def test_failed_start_frees_the_fmus(tmp_path, fmus):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    sim = Simulation(scenario("x-move", "duration=0.5"), blocker / "x.mcap", fmu_paths=fmus)
    with pytest.raises(CosimError, match="cannot create"):
        sim.run()
    assert all(f._c is None for f in (sim.plant, *sim.motors))


def test_parameter_rejected_by_the_fmu_fails_before_the_first_step(tmp_path, fmus):
    # Range checks that only the FMU knows: the CosimError carries the FMU's message and no log is left.
    # (mu.c1 = 0 is also outside the physical range; allowed here so that the FMU's own check is tested.)
    path = tmp_path / "never.mcap"
    sim = Simulation(scenario("x-move", "duration=0.5", "plant.mu.c1=0"), path, fmu_paths=fmus,
                     allow_unphysical=True)
    with pytest.raises(CosimError, match=r"mu\.c1 = 0 is out of range"):
        sim.run()
    assert not path.exists()


# ---------------------------------------------------------------------------------------------------
# Physics of short closed-loop scenarios


def test_x_move_without_traction_control(tmp_path, fmus):
    path = tmp_path / "x-move.mcap"
    s = Simulation(scenario("x-move", "duration=3.5", "traction.enabled=false"), path, fmu_paths=fmus).run()
    assert s.completed
    assert s.final_error_m < 0.005
    assert s.time_to_target_s is not None and 2.5 < s.time_to_target_s < 3.5
    assert s.peak_wheel_slip < 0.05  # a_max 1 m/s^2 is far below the ~4 m/s^2 friction limit
    a = read_topics_arrays(path, ["/planner", "/plant/truth", "/sensors/vision"])
    p, truth = a["/planner"], a["/plant/truth"]
    assert truth["x"][-1] == pytest.approx(2.0, abs=0.005)
    assert np.max(truth["vx"]) == pytest.approx(1.0, abs=0.05)  # cruises at v_max
    assert np.max(np.abs(truth["y"])) < 0.01
    cases = runs(p["case_x"].astype(int).tolist())
    assert cases[:3] == [21, 3, 4], cases
    in_case4 = p["case_x"] == 4
    assert in_case4.sum() > 100 and np.all(p["overshoot_x"][in_case4] == 1)
    assert np.all(p["overshoot_x"][p["case_x"] == 21] == 0)
    # vision over 3.5 s: about 30 frames/s minus 5 % drops
    rate = len(a["/sensors/vision"]["t"]) / (3.5 - 0.070)
    assert 30 * 0.85 <= rate <= 30.0


def test_keeper_plans_x_and_y_independently(tmp_path, fmus):
    settle = {}
    for robot_id in (1, 2):
        path = tmp_path / f"keeper-{robot_id}.mcap"
        s = Simulation(scenario("keeper", "duration=2.5", f"robot.robot_id={robot_id}"), path,
                       fmu_paths=fmus).run()
        truth = read_topics_arrays(path, ["/plant/truth"])["/plant/truth"]
        if robot_id == 1:
            assert s.completed and s.final_error_m < 0.01 and s.time_to_target_s is not None
            assert truth["x"][-1] == pytest.approx(0.4, abs=0.01)
            assert truth["y"][-1] == pytest.approx(1.5, abs=0.01)

        def settled(v, target):
            off = np.nonzero(np.abs(v - target) > 0.01)[0]
            return truth["t"][off[-1] + 1]
        settle[robot_id] = (settled(truth["x"], 0.4), settled(truth["y"], 1.5))
    # keeper: the short x move is done long before y; a field player synchronises both axes
    kx, ky = settle[1]
    fx, fy = settle[2]
    assert ky - kx > 0.5
    assert abs(fy - fx) < 0.3


# ---------------------------------------------------------------------------------------------------
# The scripting API examples


def _load_example(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_push_test_callback(tmp_path, capsys):
    r = _load_example("push_test_callback").main(tmp_path)
    s = r["summary"]
    assert isinstance(s, Summary) and s.completed and Path(s.log_path).exists()
    err = r["err_by_phase"]
    # the push displaces the robot far beyond what it wanders while holding position
    assert err["before"] < 0.005
    assert err["during"] > 5 * err["before"] and err["during"] > 0.01
    assert r["err"] == max(err.values())
    assert r["slip_by_phase"]["during"] > r["slip_by_phase"]["before"]
    assert "largest position error" in capsys.readouterr().out
    # what the callback saw is what the log holds
    truth = read_topics_arrays(s.log_path, ["/plant/truth"])["/plant/truth"]
    assert np.max(np.hypot(truth["x"], truth["y"])) == r["err"]


def test_example_sprint_with_and_without_traction_control(tmp_path):
    r = _load_example("sprint_with_and_without_traction_control").main(tmp_path)
    assert set(r) == {"with TC", "without TC"}
    on, off = r["with TC"], r["without TC"]
    for s in (on, off):
        assert isinstance(s, Summary) and s.completed and s.sim_time_s == pytest.approx(2.0)
        assert Path(s.log_path).exists() and log_summary(s.log_path).message_count > 20000
    assert on.log_path != off.log_path
    # a_max 6 m/s^2 is above the friction limit: the wheels slip; only the traction controller reacts
    assert off.peak_wheel_slip > 0.2
    assert off.lowest_safety_factor == 1.0
    # the default sprint uses the wheel method: each wheel's slip is held below the tyre peak, by
    # force limits that never exceed what the wheels are allowed
    assert on.peak_slip_after_50ms < 0.3 < off.peak_slip_after_50ms
    tw = read_topics_arrays(on.log_path, ["/traction/wheels"])["/traction/wheels"]
    assert np.all(np.abs(tw["f"]) <= tw["f_lim"] + 1e-6)
    assert np.all((tw["scale"] >= 0) & (tw["scale"] <= 1)) and np.min(tw["scale"]) < 1.0
    assert np.all(tw["mu"] > 0) and np.max(tw["a_max"]) < 6.0   # the planner got the floor's limit


# ---------------------------------------------------------------------------------------------------
# Memory: the log is streamed, nothing accumulates per tick

_MEMORY_SCRIPT = textwrap.dedent("""
    import os, sys
    from cosim.api import Simulation, load_scenario, override

    def rss():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    sim = Simulation(override(load_scenario("wet-patch"), ["duration=20"]), sys.argv[1])
    sim.start()
    marks = {}
    for k in range(1, sim.n_ticks + 1):
        sim.step()
        if k in (5000, 20000):
            marks[k] = (rss(), os.path.getsize(sys.argv[1] + ".partial"))  # written beside its target
    s = sim.finish()
    print(s.completed, marks[5000][0], marks[20000][0], marks[5000][1], os.path.getsize(sys.argv[1]))
""")


def test_memory_stays_flat_over_a_long_run(tmp_path, fmus):
    # A fresh process, so that memory freed by earlier tests cannot hide growth. RSS at 5 s and at
    # 20 s of one run: what 15 s of logging adds to the process must be far below what it writes.
    path = tmp_path / "long.mcap"
    out = subprocess.run([sys.executable, "-c", _MEMORY_SCRIPT, str(path)], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    completed, rss5, rss20, size5, size20 = out.stdout.split()
    assert completed == "True"
    growth = int(rss20) - int(rss5)
    written = int(size20) - int(size5)   # compressed bytes written meanwhile (~17 MB)
    assert written > 10e6
    assert growth < 0.25 * written and growth < 4e6, (growth, written)


def test_imposed_error_reaches_the_observer_slip_source(fmus):
    # The accelerometer is made to read nothing during [0.3, 0.7) s (error + 1 = 0) while the robot
    # accelerates at up to 2 m/s^2: the observer-vs-accelerometer residual is then up to 2 m/s^2,
    # above its threshold (~0.95), so the observer slip source must flag it and the factor drop.
    sc = from_dict_with_error(0.0)
    flags, sf = [], []
    Simulation(sc, None, fmu_paths=fmus).run(
        on_tick=lambda st: (flags.append(st.planner.slip_x), sf.append(st.planner.safety_factor)))
    flags, sf = np.array(flags), np.array(sf)
    assert flags[300:700].mean() > 0.3 and not flags[:290].any() and flags[750:].mean() < 0.05
    assert sf[300:750].min() < 0.5 and sf[:290].min() == 1.0


def from_dict_with_error(error_plus_one: float):
    from cosim.api import scenario_from_dict

    return scenario_from_dict({
        "name": "observer-error", "duration": 1.0, "seed": 2,
        "planner": {"mode": "fixed", "a_max": 2.0, "v_max": 2.0},
        "traction": {"enabled": True, "slip_source": "observer"},
        "events": [{"t": 0.0, "target": {"x": 2.0}}, {"t": 0.3, "accel_error": {"x": error_plus_one}},
                   {"t": 0.7, "accel_error": {"x": 1.0}}],
    })


def test_a_simulation_runs_once(fmus):
    sim = Simulation(scenario("x-move", "duration=0.05"), None, fmu_paths=fmus)
    first = sim.run()
    assert first.completed
    with pytest.raises(CosimError, match="already run"):
        sim.run()
