"""The loop as blocks (cosim/system): the table wires what the blocks declare, the log holds what the
blocks' topic declarations say (read back from a real MCAP file), no declared output is dead, the
wiring refuses a bad table, and the packages import one way (design.md 2)."""

from __future__ import annotations

import ast
import inspect
import math
from pathlib import Path

import pytest

from cosim.api import Simulation, load_scenario, override
from cosim.logging import TOPICS, read_messages
from cosim.system import control_blocks, estimator_blocks, fmu_blocks, motion_blocks, sensor_blocks
from cosim.system.block import Block, Port, getter
from cosim.system.build import System
from cosim.system.table import Row

ROOT = Path(__file__).resolve().parents[1]
BLOCK_CLASSES = [c for m in (control_blocks, estimator_blocks, fmu_blocks, motion_blocks, sensor_blocks)
                 for c in vars(m).values() if inspect.isclass(c) and issubclass(c, Block) and c is not Block]
#: (scenario, overrides): together every block implementation and every table variant
VARIANTS = [("wet-patch", []), ("x-move", []), ("sprint", ["estimator.kind=\"truth\""]),
            ("x-move", ["estimator.kind=\"odometry\""]), ("sprint", ["traction.method=\"report\""])]


def test_every_block_steps_on_its_declared_inputs():
    assert len(BLOCK_CLASSES) >= 17
    for cls in BLOCK_CLASSES:
        assert "from_context" in vars(cls), cls   # every block builds itself from the run's context
        params = list(inspect.signature(cls.step).parameters)
        assert params[:2] == ["self", "t_ns"], cls
        assert params[2:] == list(cls.input_names()), cls
        names = cls.output_names()
        assert len(set(names)) == len(names), cls
        for topic in cls.topics:
            assert topic in TOPICS and TOPICS[topic].is_custom, (cls, topic)


def _tick_values(sim, k_probe: int):
    """At tick k_probe, every topic field read from its declared source with the reference reader
    (`cosim.system.block.getter`, not the generated code the log uses)."""
    seen = {}
    sources = sim.system.topic_sources()

    def probe(state):
        if state.k == k_probe:
            for topic, fields in sources.items():
                seen[topic] = {f: _plain(getter(path)(sim.blocks[b])) for f, (b, path) in fields.items()}
    return probe, seen


def _plain(v):
    if hasattr(v, "tolist"):   # numpy arrays and scalars
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


@pytest.mark.parametrize("name,sets", VARIANTS)
def test_every_declared_field_reaches_its_topic(tmp_path, fmus, name, sets):
    out = tmp_path / "run.mcap"
    sim = Simulation(override(load_scenario(name), ["duration=0.2", *sets]), out, fmu_paths=fmus)
    k = 150
    probe, seen = _tick_values(sim, k)
    sim.run(on_tick=probe)
    logged = {}
    for topic, t_ns, payload in read_messages(out):
        if t_ns == k * 1_000_000 and topic in seen:
            logged[topic] = payload
    assert set(logged) == set(seen)
    for topic, values in seen.items():
        assert set(logged[topic]) == set(TOPICS[topic].field_names()), topic
        for f, v in values.items():
            got = logged[topic][f]
            if isinstance(v, float) and math.isnan(v):
                assert got is None or math.isnan(got), (topic, f)
            else:
                assert got == v, (topic, f, got, v)


def test_the_variants_log_every_catalogue_topic_and_use_every_declared_output(fmus):
    topics, used, declared = set(), set(), set()
    for name, sets in VARIANTS:
        sim = Simulation(override(load_scenario(name), ["duration=0.01", *sets]), fmu_paths=fmus)
        for src, out, _dst, _inp, _delayed in sim.system.connections:
            used.add((type(sim.blocks[src]).__name__, out))
        for blk in sim.blocks.values():
            declared.update((type(blk).__name__, o) for o in type(blk).output_names())
    import tempfile

    for name, sets in VARIANTS:   # with a log: the topics and the outputs they show
        with tempfile.TemporaryDirectory() as tmp:
            sim = Simulation(override(load_scenario(name), ["duration=0.01", *sets]), Path(tmp) / "r.mcap",
                             fmu_paths=fmus)
        for topic, fields in sim.system.topic_sources().items():
            topics.add(topic)
            for b, path in fields.values():
                used.add((type(sim.blocks[b]).__name__, path.split(".")[0].split("[")[0]))
        for blk in sim.blocks.values():
            topics.update(type(blk).extra_topics)
    assert topics == {t for t, e in TOPICS.items() if e.is_custom}
    assert declared - used == set(), "declared outputs nothing reads nor logs"


class _Src(Block):
    outputs = (Port("y"),)

    def __init__(self):
        self.y = 1.0

    def step(self, t_ns):
        pass


class _Dst(Block):
    inputs = (Port("u"), Port.optional("v", 2.0))
    outputs = (Port("z"),)

    def step(self, t_ns, u, v):
        self.z = u + v


def test_the_wiring_refuses_a_bad_table():
    def system(rows, blocks):
        return System(rows, blocks, logged=False)

    ok = system([Row("a", _Src), Row("b", _Dst, {"u": "a.y"})], {"a": _Src(), "b": _Dst()})
    ok.tick(0)
    assert ok.blocks["b"].z == 3.0   # the unconnected input took its default
    with pytest.raises(ValueError, match="b.u: not connected"):
        system([Row("a", _Src), Row("b", _Dst)], {"a": _Src(), "b": _Dst()})
    with pytest.raises(ValueError, match="runs later; write 'prev:a.y'"):
        system([Row("b", _Dst, {"u": "a.y"}), Row("a", _Src)], {"a": _Src(), "b": _Dst()})
    later = system([Row("b", _Dst, {"u": "prev:a.y"}), Row("a", _Src)], {"a": _Src(), "b": _Dst()})
    assert later.connections == [("a", "y", "b", "u", True)]
    with pytest.raises(ValueError, match="runs earlier, its value is this tick's; write 'a.y'"):
        system([Row("a", _Src), Row("b", _Dst, {"u": "prev:a.y"})], {"a": _Src(), "b": _Dst()})
    with pytest.raises(ValueError, match="no output 'a.w'"):
        system([Row("a", _Src), Row("b", _Dst, {"u": "a.w"})], {"a": _Src(), "b": _Dst()})
    with pytest.raises(ValueError, match=r"no input\(s\) \['q'\]"):
        system([Row("a", _Src), Row("b", _Dst, {"u": "a.y", "q": "a.y"})], {"a": _Src(), "b": _Dst()})

    class Wrong(_Dst):
        def step(self, t_ns, v, u):
            pass
    with pytest.raises(ValueError, match="differ from the declared inputs"):
        system([Row("a", _Src), Row("b", _Dst, {"u": "a.y"})], {"a": _Src(), "b": Wrong()})


def test_the_fmu_part_is_the_table_the_ssp_export_writes():
    from cosim.fmu import ssp

    src = inspect.getsource(ssp)
    assert "from cosim.system.fmu_blocks import CONNECTIONS" in src
    assert {(s[0], d[0]) for s, d in fmu_blocks.CONNECTIONS} == {
        *((f"motor{i}", "plant") for i in (1, 2, 3)), *(("plant", f"motor{i}") for i in (1, 2, 3))}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_imports_flow_one_way():
    """cosim.cli -> cosim.master -> cosim.system -> the blocks' packages; the core imports nothing
    of the CLI; the motion stack, the control code, the sensors and the observers never the master,
    the system or fmpy."""
    def under(pkg: str):
        return [p for p in (ROOT / pkg).rglob("*.py")]

    for path in under("cosim") + under("observers"):
        rel = path.relative_to(ROOT).as_posix()
        imported = _imports(path)
        if not rel.startswith("cosim/cli/") and rel != "cosim/__main__.py":   # `python -m cosim`
            assert not {m for m in imported if m == "cosim.cli" or m.startswith("cosim.cli.")}, rel
        if rel.split("/")[0] == "observers" or rel.split("/")[1] in ("motion", "control", "sensors", "logging"):
            bad = {m for m in imported if m.split(".")[0] == "fmpy" or m in ("cosim.master", "cosim.fmu") or m.startswith("cosim.fmu.")
                   or m.startswith("cosim.system")}
            assert not bad, (rel, bad)


def test_cosim_system_prints_the_table(capsys, fmus):
    from cosim.cli import main

    assert main(["system", "wet-patch"]) == 0
    out = capsys.readouterr().out
    assert "16 blocks" in out and "angle <- z^-1 plant.angle" in out and "-> /sensors/vision" in out
    assert "U <- controller.U" in out and "(FMU, steps t_k -> t_k+1" in out
    assert main(["system", "x-move", "--no-log"]) == 0
    assert "wheel_traction" not in capsys.readouterr().out   # the report method
    assert main(["system", "wet-patch", "--code"]) == 0
    assert "def tick(t_ns):" in capsys.readouterr().out
    assert main(["system", "no-such-scenario"]) == 2
    assert "cosim: error:" in capsys.readouterr().err


def test_a_script_may_replace_the_inputs_between_ticks(fmus):
    """sim.inputs, changed in place or replaced by a new RunInputs, is what the blocks see."""
    from cosim.run.manipulators import RunInputs

    sims = []
    for replace in (False, True):
        sim = Simulation(override(load_scenario("x-move"), ["duration=1"]), fmu_paths=fmus)
        sim.start()
        sim.step()   # the scenario's event at t = 0 sets its target (2, 0); then the script's
        if replace:
            sim.inputs = RunInputs(target=(0.0, 0.5, 0.0, 0.0, 0.0))
        else:
            sim.inputs.target = (0.0, 0.5, 0.0, 0.0, 0.0)
        for _ in range(400):
            sim.step()
        assert sim.blocks["inputs"].target == (0.0, 0.5, 0.0, 0.0, 0.0)
        sims.append((sim.blocks["plant"].x, sim.blocks["plant"].y, sim.finish().final_error_m))
    assert sims[0] == sims[1]
    assert sims[0][1] > 0.05 and abs(sims[0][0]) < 0.01   # it went for (0, 0.5), not for x = 2
    with pytest.raises(Exception, match="inputs: expected a cosim.run.manipulators.RunInputs"):
        Simulation(override(load_scenario("x-move"), ["duration=1"]), fmu_paths=fmus).inputs = (1, 2)


def test_a_block_sees_only_the_blocks_it_declares_and_they_are_built_first(fmus):
    """`Block.uses`: the build order is declared. A table that builds a used block later is refused
    naming both; a from_context that reads a block it does not declare finds nothing."""
    import numpy as np

    from cosim.config.scenario import load
    from cosim.system.build import Context, build_blocks
    from cosim.system.table import system_table

    ctx = Context(load("wet-patch"), fmus, None, np.random.default_rng(1), 1e-3)
    assert ctx.wheel_method
    rows = system_table(ctx.method, "observer", True)
    names = [r.name for r in rows]
    assert names.index("encoders") < names.index("fused")
    built = build_blocks(ctx, rows)
    assert list(built) == names and ctx.blocks is built
    for row in rows:   # every declared use is a block of the table built before it
        for use in row.implementation.uses:
            if use.rstrip("?") in names:
                assert names.index(use.rstrip("?")) < names.index(row.name), (row.name, use)

    late = [r for r in rows if r.name != "encoders"]
    late.insert(late.index(next(r for r in late if r.name == "fused")) + 1, rows[names.index("encoders")])
    ctx = Context(load("wet-patch"), fmus, None, np.random.default_rng(1), 1e-3)
    with pytest.raises(ValueError, match=r"estimator \(KalmanEstimator\) uses block 'encoders'"):
        build_blocks(ctx, late)

    class Peeker(Block):   # reads a block it does not declare
        @classmethod
        def from_context(cls, ctx):
            return ctx.blocks["encoders"]

    # an optional use ("wheel_traction?" of the controller) the table builds later is refused too
    ctl = [r for r in rows if r.name != "wheel_traction"]
    ctl.insert(names.index("controller"), rows[names.index("wheel_traction")])
    ctx = Context(load("wet-patch"), fmus, None, np.random.default_rng(1), 1e-3)
    with pytest.raises(ValueError, match=r"controller \(Controller\) uses block 'wheel_traction'"):
        build_blocks(ctx, ctl)

    ctx = Context(load("wet-patch"), fmus, None, np.random.default_rng(1), 1e-3)
    with pytest.raises(KeyError, match="encoders"):
        build_blocks(ctx, [*rows[:2], Row("peek", Peeker)])


def test_a_value_the_log_cannot_encode_names_its_topic(fmus, tmp_path, monkeypatch):
    """The per-tick log writer (one generated call for every topic) names the topic whose payload
    JSON cannot hold, as McapLog.write does, and the log stays readable."""
    from cosim.logging.reader import log_summary

    sim = Simulation(override(load_scenario("x-move"), ["duration=0.05"]), tmp_path / "x.mcap", fmu_paths=fmus)
    monkeypatch.setattr(fmu_blocks.Motors, "P_elec", property(lambda self: [2 ** 70, 0.0, 0.0]))
    summary = sim.run()
    assert not summary.completed and summary.error.startswith("/motors: payload cannot be encoded as JSON")
    assert log_summary(tmp_path / "x.mcap").message_count > 0   # finalized, readable
