"""Scene validation: every bad input is refused before work, naming the field (exit 2)."""
import math
import subprocess
import sys
from pathlib import Path

import pytest

from fem_shells.cli import main
from fem_shells.scene import SceneError, load_scene, schema_markdown, to_toml

#: the inner loop of development (make test-fast): unit tests, seconds each
pytestmark = pytest.mark.fast

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted((ROOT / "scenes").glob("*.toml"))


def _write(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


BAD = {
    "unknown key": ("[shell]\nradiuss = 1.0\n", "shell.radiuss"),
    "unknown section": ("[shel]\nradius = 1.0\n", "[shel]"),
    "unknown analysis": ("[analysis.bucklin]\nmodes = 2\n", "[analysis.bucklin]"),
    "wrong type": ("[shell]\nyoung = \"stiff\"\n", "shell.young"),
    "bool for number": ("[shell]\nyoung = true\n", "shell.young"),
    "invalid toml": ("[shell\nyoung = 1\n", "invalid TOML"),
    "zero young": ("[shell]\nyoung = 0.0\n", "shell.young"),
    "negative bending": ("[shell]\nbending = -1.0\n", "shell.bending"),
    "negative radius": ("[shell]\nradius = -2.0\n", "shell.radius"),
    "poisson too large": ("[shell]\npoisson = 0.5\n", "shell.poisson"),
    "poisson too small": ("[shell]\npoisson = -1.0\n", "shell.poisson"),
    "bending and fvk": ("[shell]\nbending = 1.0\nfvk = 100.0\n", "shell.bending and shell.fvk"),
    "bad choice": ("[shell]\nrest_curvature = \"saddle\"\n", "shell.rest_curvature"),
    "charges not 12": ("[defects]\nlayout = \"custom\"\nsites = [{position = [0, 0, 1], charge = 5}, "
                       "{position = [0, 0, -1], charge = 5}]\n", "Σq = 12"),
    "defects too close": ("[defects]\nlayout = \"custom\"\ncore = 0.1\nsites = ["
                          "{position = [0, 0, 1], charge = 3}, {position = [0, 0.1, 1], charge = 3}, "
                          "{position = [1, 0, 0], charge = 3}, {position = [-1, 0, 0], charge = 3}]\n",
                          "defects.core"),
    "charge of 6": ("[defects]\nlayout = \"custom\"\nsites = [{position = [0, 0, 1], charge = 6}, "
                    "{position = [0, 0, -1], charge = 6}]\n", "defects.sites[0].charge"),
    "deficits not 4π": ("[defects]\nlayout = \"custom\"\nsites = [{position = [0, 0, 1], deficit = 3.0}, "
                        "{position = [0, 0, -1], deficit = 3.0}, {position = [1, 0, 0], deficit = 3.0}, "
                        "{position = [-1, 0, 0], deficit = 3.0}]\n", "Σs = 4π"),
    "deficit of 2π": ("[defects]\nlayout = \"custom\"\nsites = [{position = [0, 0, 1], deficit = 6.3}, "
                      "{position = [0, 0, -1], deficit = 6.2663706}]\n", "defects.sites[0].deficit"),
    "charge and deficit": ("[defects]\nlayout = \"custom\"\nsites = [{position = [0, 0, 1], charge = 6, "
                           "deficit = 6.2832}]\n", "defects.sites[0]"),
    "site with unknown key": ("[defects]\nlayout = \"custom\"\nsites = [{position = [0, 0, 1], q = 12}]\n",
                              "defects.sites[0]"),
    "euler counts not 12": ("[defects]\nlayout = \"euler\"\ncounts = [1, 1, 1]\n", "defects.counts"),
    "euler counts not integers": ("[defects]\nlayout = \"euler\"\ncounts = [0, 0, 12.0]\n", "defects.counts"),
    "euler counts negative": ("[defects]\nlayout = \"euler\"\ncounts = [4, 1, -2]\n", "defects.counts"),
    "euler without counts": ("[defects]\nlayout = \"euler\"\n", "defects.counts"),
    "counts without euler": ("[defects]\nlayout = \"octahedral\"\ncounts = [0, 6, 0]\n", "defects.counts"),
    "orientation of two angles": ("[defects]\nlayout = \"octahedral\"\norientation = [10, 20]\n",
                                  "defects.orientation"),
    "orientation not numbers": ("[defects]\nlayout = \"octahedral\"\norientation = [10, \"x\", 0]\n",
                                "defects.orientation"),
    "orientation not a list": ("[defects]\nlayout = \"octahedral\"\norientation = 90\n",
                               "defects.orientation"),
    "site without charge": ("[defects]\nlayout = \"custom\"\nsites = [{position = [0, 0, 1]}]\n",
                            "defects.sites[0]"),
    "site at origin": ("[defects]\nlayout = \"custom\"\nsites = [{position = [0, 0, 0], charge = 12}]\n",
                       "defects.sites[0].position"),
    "mesh larger than R": ("[shell]\nradius = 0.5\n[mesh]\nsize = 0.6\n", "mesh.size"),
    "bad degree": ("[mesh]\ndegree = 3\n", "mesh.degree"),
    "volume ratio under pressure control": ("[analysis.equilibrium]\nvolume_ratio = 0.9\n",
                                            "analysis.equilibrium.volume_ratio"),
    "pressure under volume control": ("[load]\ncontrol = \"volume\"\n[analysis.equilibrium]\npressure = 1.0\n",
                                      "analysis.equilibrium.pressure"),
    "zero modes": ("[analysis.buckling]\nmodes = 0\n", "analysis.buckling.modes"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scene_is_refused_with_field_name(case, tmp_path, capsys):
    text, field = BAD[case]
    path = _write(tmp_path, text)
    with pytest.raises(SceneError, match=None) as err:
        load_scene(path)
    assert field in str(err.value)
    assert main(["check", str(path)]) == 2
    out, errtext = capsys.readouterr()
    assert field in errtext and "Traceback" not in errtext
    assert len(errtext.strip().splitlines()) == 1


def test_missing_file_is_refused(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nope.toml")]) == 2
    assert "not found" in capsys.readouterr().err


@pytest.mark.parametrize("override, field", [("shell.young=-3", "shell.young"),
                                             ("young=3", "shell.young"),
                                             ("shell.fvk=1e3", "shell.bending and shell.fvk"),
                                             ("mesh.size=2.0", "mesh.size")])
def test_bad_override_is_refused(override, field, tmp_path, capsys):
    path = _write(tmp_path, "[shell]\nbending = 1.0\n")
    assert main(["check", str(path), "--set", override]) == 2
    assert field in capsys.readouterr().err


def test_run_refuses_bad_input_before_writing_anything(tmp_path):
    path = _write(tmp_path, "[shell]\nyoung = 0.0\n")
    out = tmp_path / "out"
    assert main(["run", str(path), "-o", str(out)]) == 2
    assert not out.exists()


def test_console_script_exits_2(tmp_path):
    path = _write(tmp_path, "[shell]\npoisson = 0.7\n")
    proc = subprocess.run([sys.executable, "-m", "fem_shells.cli", "check", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "shell.poisson" in proc.stderr and "Traceback" not in proc.stderr


def test_overrides_and_derived_numbers(tmp_path):
    path = _write(tmp_path, "[shell]\nradius = 2.0\nyoung = 100.0\n")
    scene = load_scene(path, ["shell.bending=4.0", "load.control=volume", "analysis.buckling.modes=3"])
    d = scene.derived()
    assert d["fvk"] == pytest.approx(100.0 * 4.0 / 4.0)
    assert d["p_c_classical"] == pytest.approx(4 * (4.0 * 100.0) ** 0.5 / 4.0)
    assert d["thickness"] == pytest.approx((12 * (1 - 1 / 9) * 4.0 / 100.0) ** 0.5)
    l = d["l_c"]
    assert l * (l + 1) == pytest.approx(d["fvk"] ** 0.5)
    assert scene["load"]["control"] == "volume" and scene.asks("buckling") and not scene.asks("equilibrium")


def test_fvk_sets_bending():
    scene = load_scene(None, ["shell.young=50.0", "shell.radius=0.5", "shell.fvk=200.0"])
    assert scene.bending == pytest.approx(50.0 * 0.25 / 200.0)


@pytest.mark.parametrize("path", SCENES, ids=[p.name for p in SCENES])
def test_shipped_scenes_validate_and_round_trip(path, tmp_path):
    scene = load_scene(path)
    again = load_scene(_write(tmp_path, to_toml(scene), "again.toml"))
    assert again.data == scene.data


def test_platonic_layouts_satisfy_euler():
    for layout, count in (("icosahedral", 12), ("octahedral", 6), ("tetrahedral", 4),
                          ("cube_cones", 8), ("dodecahedron_cones", 20)):
        scene = load_scene(None, [f"defects.layout={layout}"])
        found = scene.disclinations()
        assert len(found) == count
        assert sum(d.angle_deficit for d in found) == pytest.approx(4 * 3.141592653589793, rel=1e-14)


def test_docs_scenes_md_is_in_step_with_schema():
    assert (ROOT / "docs" / "scenes.md").read_text().strip() == schema_markdown().strip()


def test_non_utf8_scene_is_refused(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b"\xff\xfe[shell]\n")
    assert main(["check", str(path)]) == 2
    assert "UTF-8" in capsys.readouterr().err


@pytest.mark.parametrize("argv, field", [
    (["spectrum", "--shape", "/nonexistent/shape.xdmf"], "--shape"),
    (["spectrum", "--solid", "cube", "--lmax", "100000"], "--lmax"),
    (["spectrum", "--solid", "cube", "--lmax", "0"], "--lmax"),
    (["spectrum", "--solid", "prism"], "--solid"),
])
def test_bad_spectrum_arguments_exit_2(argv, field, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err


def test_output_that_is_a_file_is_refused(tmp_path, capsys):
    path = _write(tmp_path, "[shell]\nbending = 1.0\n")
    assert main(["run", str(path), "-o", str(path)]) == 2
    assert "-o" in capsys.readouterr().err


def test_check_prints_the_sites(tmp_path, capsys):
    """A custom cube cone set (8 deficits of π/2) validates, and check lists each site."""
    corners = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    sites = ", ".join(f"{{position = [{x}, {y}, {z}], deficit = {math.pi / 2!r}}}" for x, y, z in corners)
    path = _write(tmp_path, f'[defects]\nlayout = "custom"\ncore = 0.05\nsites = [{sites}]\n')
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("# site ")]
    assert len(lines) == 8 and all("charge = 1.5," in line and "deficit = 1.5708" in line for line in lines)
    assert f"+{1 / math.sqrt(3):.6f}" in lines[-1]


def test_euler_scene_layout(tmp_path):
    scene = load_scene(None, ["defects.layout=euler", "defects.counts=[4, 0, 0]", "defects.orientation=[0, 90, 0]"])
    found = scene.disclinations()
    assert [d.charge for d in found] == [3.0] * 4
    assert found[0].position == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)   # +z turned by Ry(90°)
    again = load_scene(_write(tmp_path, to_toml(scene), "again.toml"))
    assert again.data == scene.data


def test_volume_controlled_cycle_refuses_p_max():
    """A volume-controlled cycle deflates to v_min; a p_max there is a mistake, named."""
    with pytest.raises(SceneError, match=r"analysis\.cycle\.p_max: needs load\.control = 'pressure'"):
        load_scene(None, ["load.control=volume", "analysis.cycle.p_max=1.0"])
    scene = load_scene(None, ["load.control=volume", "analysis.cycle.v_min=0.8"])
    assert scene["analysis.cycle"]["v_min"] == 0.8


def test_buckling_shift_ratio_is_refused_where_it_cannot_apply():
    """analysis.buckling.shift_ratio is a shift of the linearised eigen-solve as p/p_c: a path
    onset (which chooses its own shifts), a pure membrane (no p_c), a negative ratio and one
    not above the base state's pressure are refused by name."""
    buckling = ["analysis.buckling.modes=5", "analysis.buckling.shift_ratio=0.9"]
    with pytest.raises(SceneError, match=r"analysis\.buckling\.shift_ratio: only for onset = 'linearised'"):
        load_scene(None, buckling + ["analysis.buckling.onset=path"])
    with pytest.raises(SceneError, match=r"analysis\.buckling\.shift_ratio: is a ratio to p_c"):
        load_scene(None, buckling + ["shell.bending_model=none"])
    with pytest.raises(SceneError, match=r"analysis\.buckling\.shift_ratio: must be >= 0"):
        load_scene(None, ["analysis.buckling.shift_ratio=-0.5"])
    with pytest.raises(SceneError, match=r"analysis\.buckling\.shift_ratio: 0\.9 is not above the base"):
        load_scene(None, buckling + ["analysis.equilibrium.pressure_ratio=0.95"])
    assert load_scene(None, buckling)["analysis.buckling"]["shift_ratio"] == 0.9
