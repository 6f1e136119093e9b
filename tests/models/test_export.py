"""Module meshes and the topology command's files."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from models.curves import JigsawCurve
from models.errors import ParameterError
from models.export import planar_module_mesh, spherical_module_mesh, write_meshes
from models.solids import make_solid
from models.topology import build_topology, planar_tab_misfit, spherical_area
from test_topology import chart_distance, on_sphere, sketch_corners  # tests/models/test_topology.py

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def module():
    return build_topology(make_solid("cube", 150.0), JigsawCurve(150.0, ds=1.5)).modules[2]


def test_planar_module_extrusion_is_a_closed_solid_of_area_times_thickness(module, tmp_path):
    mesh = planar_module_mesh(module, 4.0)
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(module.polygon.area * 4.0, rel=1e-9)
    mesh.export(tmp_path / "m.stl")
    assert trimesh.load(tmp_path / "m.stl").volume == pytest.approx(mesh.volume, rel=1e-6)


def test_spherical_shell_is_closed_with_the_shell_volume(module):
    t = 5.0
    R = module.chart.radius
    mesh = spherical_module_mesh(module, t)
    assert mesh.is_watertight and mesh.is_winding_consistent
    # Exact shell volume: area on the sphere times (R^3 - (R - t)^3) / (3 R^2); flat facets cut a little off.
    area = spherical_area(module.spherical, module.chart.f, R)
    exact = area * (R**3 - (R - t) ** 3) / (3 * R**2)
    assert mesh.volume == pytest.approx(exact, rel=5e-3)
    r = np.linalg.norm(mesh.vertices, axis=1)
    assert r.max() == pytest.approx(R) and r.min() == pytest.approx(R - t)


def test_topology_cli_contract(tmp_path):
    out = tmp_path / "topo"
    proc = subprocess.run(
        [sys.executable, "-m", "puzzlebot", "topology", "--solid", "cube", "--curve", "jigsaw", "--A", "0.3",
         "--C", "0.14", "--theta", "70", "--n", "2", "--edge", "150", "--out", str(out), "--json"],
        cwd=ROOT, capture_output=True, text=True, check=True)
    result = json.loads(proc.stdout)  # stdout holds the JSON object and nothing else
    for key in ("solid", "modules", "limbs_per_module", "sphere_radius", "sphere_area_rel_error",
                "max_neighbour_gap", "files"):
        assert key in result
    assert result["modules"] == 6 and result["limbs_per_module"] == 4
    assert result["sphere_radius"] == pytest.approx(150.0 * 3**0.5 / 2)
    assert result["sphere_area_rel_error"] < 1e-6 and result["max_neighbour_gap"] < 1e-9 * result["sphere_radius"]
    assert all(Path(f).exists() for f in result["files"])
    data = json.loads((out / "modules.json").read_text())
    assert len(data["modules"]) == 6
    for m in data["modules"]:
        sph = np.array(m["spherical_outline_mm"])
        assert np.allclose(np.linalg.norm(sph, axis=1), result["sphere_radius"])
        assert np.array(m["planar_outline_mm"]).shape == (len(sph), 2)
        assert [nb["edge"] for nb in m["neighbours"]] == [0, 1, 2, 3]
        assert {nb["module"] for nb in m["neighbours"]} <= set(range(6)) - {m["index"]}


def test_topology_cli_passes_every_curve_parameter_on(tmp_path):
    """Non-default values: each must reach the curve, and the summary must agree with independent truths."""
    out = tmp_path / "topo"
    proc = subprocess.run(
        [sys.executable, "-m", "puzzlebot", "topology", "--solid", "octahedron", "--curve", "jigsaw", "--A", "0.2",
         "--C", "0.1", "--theta", "75", "--n", "1", "--edge", "120", "--thickness", "3", "--out", str(out), "--json"],
        cwd=ROOT, capture_output=True, text=True, check=True)
    result = json.loads(proc.stdout)
    data = json.loads((out / "modules.json").read_text())
    assert {k: data["curve"][k] for k in ("edge", "A", "C", "theta", "n", "construction")} == dict(
        edge=120.0, A=0.2, C=0.1, theta=75.0, n=1, construction="consistent")
    assert data["solid"] == result["solid"] == "octahedron" and data["edge_mm"] == 120.0
    assert result["sphere_radius"] == pytest.approx(120 / 2**0.5) == data["sphere_radius_mm"]
    assert result["modules"] == 8 and result["limbs_per_module"] == 3
    assert result["male_tabs_per_edge"] == 1 and result["curve_is_odd"] is True
    assert result["sphere_coverage_error"] == 0.0
    # The narrowest planar neck: tab k's sketch neck corners on the sphere, measured in the module's own chart
    # (every directed edge of the octahedron is equivalent; k = 2 is the neighbour's tab, i.e. a female slot).
    solid = make_solid("octahedron", 120.0)
    curve = JigsawCurve(120.0, A=0.2, C=0.1, theta=75.0, n=1)
    necks = [chart_distance(solid, 0, on_sphere(solid, 0, 0, sketch_corners(curve, k)["neck"])) for k in (1, 2)]
    assert abs(necks[0] - necks[1]) > 0.1  # so that min and max differ
    assert result["min_neck_width_mm"] == pytest.approx(min(necks), rel=1e-9)
    misfit = planar_tab_misfit(build_topology(solid, curve))
    assert data["planar_tab_misfit"]["worst"] == misfit["worst"]
    for key in ("bottom_width_excess_mm", "neck_width_excess_mm", "penetration_mm"):
        assert result[f"planar_tab_{key}"] == pytest.approx(misfit[key]) == data["planar_tab_misfit"][key]
    meshes = sorted(Path(f).name for f in result["files"] if "/meshes/" in f)
    assert meshes == [f"module0_3limb_{k}.{x}" for k in ("planar", "spherical") for x in ("obj", "stl")]
    thick = trimesh.load(out / "meshes" / "module0_3limb_planar.stl")
    assert np.ptp(thick.vertices[:, 2]) == pytest.approx(3.0)


def test_topology_cli_printed_construction_is_not_odd(tmp_path, capsys):
    from puzzlebot.cli import main

    argv = ["topology", "--solid", "octahedron", "--construction", "printed", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["curve_is_odd"] is False
    assert json.loads((tmp_path / "modules.json").read_text())["curve"]["construction"] == "printed"


@pytest.mark.parametrize("thickness", ["0", "-1", "200"])
def test_topology_cli_checks_the_thickness_before_writing_anything(tmp_path, capsys, thickness):
    from puzzlebot.cli import main

    out = tmp_path / "topo"
    assert main(["topology", "--thickness", thickness, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"thickness = {float(thickness)!r} is invalid; valid range: (0, 129.904) mm" in err
    assert "sphere's radius R" in err
    assert not out.exists()
    out.mkdir()  # an existing directory stays as it was
    assert main(["topology", "--solid", "tetrahedron", "--thickness", thickness, "--out", str(out)]) == 2
    assert list(out.iterdir()) == []


def test_mesh_thickness_bounds(module):
    R = module.chart.radius
    with pytest.raises(ParameterError, match=r"thickness = 0\.0 is invalid"):
        planar_module_mesh(module, 0.0)
    with pytest.raises(ParameterError, match=r"thickness = 200\.0 is invalid; valid range: \(0, 129\.904\) mm.*radius"):
        spherical_module_mesh(module, 200.0)
    assert spherical_module_mesh(module, 0.99 * R).is_watertight


def test_write_meshes_writes_one_module_of_each_type(tmp_path):
    topo = build_topology(make_solid("cuboctahedron", 60.0), JigsawCurve(60.0, ds=1.0, sine_samples=9))
    paths = write_meshes(topo, tmp_path, 2.0, formats=("stl",))
    names = sorted(p.name for p in paths)
    first = {n: min(m.index for m in topo.modules if m.n_limbs == n) for n in (3, 4)}
    assert names == sorted(f"module{first[n]}_{n}limb_{k}.stl" for n in (3, 4) for k in ("planar", "spherical"))
    assert sorted(p.name for p in tmp_path.iterdir()) == names


def test_topology_cli_bad_input_is_one_line_and_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "puzzlebot", "topology", "--theta", "95", "--out", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2
    assert "theta = 95.0" in proc.stderr and "valid range" in proc.stderr and "Traceback" not in proc.stderr


def test_topology_cli_refuses_jigsaw_parameters_for_a_sinusoidal_curve(tmp_path, capsys):
    from puzzlebot.cli import main

    assert main(["topology", "--curve", "sinusoidal", "--C", "0.2", "--out", str(tmp_path)]) == 2
    assert "--C = 0.2: the sinusoidal curve has no jigsaw lock" in capsys.readouterr().err
