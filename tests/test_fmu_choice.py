"""Another FMU by choice (`--fmu plant=PATH`, a scenario's [fmus] table; issue 21): checked against
the variables the blocks need before any binary is loaded; the project's own build is checked
against the checksums `cosim build-fmus` records (a corrupted or swapped file: "rebuild")."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.api import Simulation, load_scenario, override
from cosim.cli import main
from cosim.config.scenario import from_dict, with_fmus
from cosim.errors import CosimError

ROOT = Path(__file__).resolve().parent.parent


def _edited(src: Path, out: Path, old: str, new: str) -> Path:
    """A copy of the FMU `src` with its modelDescription.xml edited."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                assert old in text
                data = text.replace(old, new, 1).encode()
            zout.writestr(item, data)
    return out


def _sc(**fmus):
    return with_fmus(override(load_scenario("x-move"), ["duration=0.05"]), {k: str(v) for k, v in fmus.items()})


def test_a_copy_of_the_plant_runs_through_fmu(fmus, tmp_path):
    plant = shutil.copy(fmus["TurtlePlant"], tmp_path / "MyPlant.fmu")
    sim = Simulation(_sc(plant=plant), tmp_path / "r.mcap")
    assert sim.run().completed
    assert sim.fmu_paths["TurtlePlant"] == Path(plant)
    assert sim.metadata()["fmu_hashes"]["TurtlePlant"].startswith("file sha256 ")


def test_a_missing_variable_is_one_line_exit_2(fmus, tmp_path):
    bad = _edited(fmus["TurtlePlant"], tmp_path / "P.fmu", 'name="wheel[2].slip"', 'name="wheel[2].slipx"')
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "x-move", "--fmu", f"plant={bad}",
                        "--out", tmp_path / "r.mcap"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == (f"cosim: error: fmus.plant: {bad}: the plant block needs the Real output "
                                "'wheel[2].slip'; the FMU has no such variable")
    assert not (tmp_path / "r.mcap").exists()


def test_a_differently_typed_variable_is_named(fmus, tmp_path):
    # the motor's output P_elec declared as an Integer (variability discrete: valid FMI 2.0)
    md = zipfile.ZipFile(fmus["DCMotor"]).read("modelDescription.xml").decode()
    start = md.index('name="P_elec"')
    decl = md[start:md.index("</ScalarVariable>", start)]
    new = decl.replace('variability="continuous"', 'variability="discrete"').replace('<Real unit="W"/>', "<Integer/>")
    bad = _edited(fmus["DCMotor"], tmp_path / "M.fmu", decl, new)
    with pytest.raises(CosimError, match=r"fmus\.motor: .*needs the Real output 'P_elec'; the FMU's 'P_elec' is an? Integer output"):
        Simulation(_sc(motor=bad), None)


def test_the_plant_given_as_the_motor_is_named_not_a_key_error(fmus):
    with pytest.raises(CosimError, match=r"fmus\.motor: .*needs the Real input 'U_cmd'"):
        Simulation(_sc(motor=fmus["TurtlePlant"]), None)
    assert main(["export-ssp", "/nonexistent/x.ssp", "--fmu", f"motor={fmus['TurtlePlant']}"]) == 2


def test_a_scenario_fmus_table_is_relative_to_its_file(fmus, tmp_path):
    shutil.copy(fmus["TurtlePlant"], tmp_path / "P.fmu")
    (tmp_path / "s.toml").write_text('duration = 0.05\n[fmus]\nplant = "P.fmu"\n')
    from cosim.config.scenario import load

    sc = load(tmp_path / "s.toml")
    assert sc.section("fmus") == {"plant": str(tmp_path / "P.fmu")}
    assert from_dict(sc.to_dict(), "<sweep>").section("fmus") == sc.section("fmus")   # as a sweep ships it
    with pytest.raises(CosimError, match=r"fmus\.tyre: unknown"):
        from_dict({"fmus": {"tyre": "x.fmu"}})
    assert main(["run", "x-move", "--fmu", "plant"]) == 2
    assert main(["run", "x-move", "--fmu", "plant=a.fmu", "--fmu", "plant=b.fmu"]) == 2


def test_a_sweep_takes_fmu_choices(fmus, tmp_path):
    from cosim.sweep import expand, load_spec

    shutil.copy(fmus["TurtlePlant"], tmp_path / "P.fmu")
    (tmp_path / "sw.toml").write_text('[sweep]\nscenarios = ["x-move"]\nset = ["duration=0.05"]\n'
                                      '[params]\n"planner.a_max" = { list = [1.0, 2.0] }\n')
    runs = expand(load_spec(tmp_path / "sw.toml"), fmus={"plant": str(tmp_path / "P.fmu")})
    assert [r.scenario["fmus"] for r in runs] == [{"plant": str(tmp_path / "P.fmu")}] * 2


@pytest.fixture
def own_build(fmus, tmp_path, monkeypatch):
    """A copy of fmus/build (archives and build records) that cosim takes for the project's own."""
    import cosim.fmu.build as build

    folder = tmp_path / "build"
    folder.mkdir()
    for model, path in fmus.items():
        shutil.copy(path, folder / path.name)
        shutil.copy(build._stamp(model), folder / f"{path.name}.sha256")
    monkeypatch.setattr(build, "BUILD_DIR", folder)
    return {m: folder / p.name for m, p in fmus.items()}


def test_own_build_corrupted_in_the_middle_is_refused_before_loading(own_build):
    path = own_build["TurtlePlant"]
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(64)
    path.write_bytes(bytes(data))
    with pytest.raises(CosimError, match=r"not the file `cosim build-fmus` built .*rebuild with `cosim build-fmus --force`"):
        Simulation(override(load_scenario("x-move"), ["duration=0.05"]), None, fmu_paths=own_build)


def test_own_build_plant_copied_over_the_motor_says_rebuild(own_build):
    shutil.copy(own_build["TurtlePlant"], own_build["DCMotor"])
    with pytest.raises(CosimError, match=r"DCMotor\.fmu: not the file `cosim build-fmus` built.*rebuild"):
        Simulation(override(load_scenario("x-move"), ["duration=0.05"]), None, fmu_paths=own_build)
