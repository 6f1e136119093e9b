"""Module meshes and the topology command's files."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from models.curves import JigsawCurve
from models.export import planar_module_mesh, spherical_module_mesh
from models.solids import make_solid
from models.topology import build_topology, spherical_area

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


def test_topology_cli_bad_input_is_one_line_and_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "puzzlebot", "topology", "--theta", "95", "--out", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2
    assert "theta = 95.0" in proc.stderr and "valid range" in proc.stderr and "Traceback" not in proc.stderr


def test_topology_cli_refuses_jigsaw_parameters_for_a_sinusoidal_curve(tmp_path, capsys):
    from puzzlebot.cli import main

    assert main(["topology", "--curve", "sinusoidal", "--C", "0.2", "--out", str(tmp_path)]) == 2
    assert "--C = 0.2: the sinusoidal curve has no jigsaw lock" in capsys.readouterr().err
