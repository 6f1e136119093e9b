"""Export: VTU round trip through meshio, PNG of undeformed and deformed meshes."""

import meshio
import numpy as np
from matplotlib.image import imread
from shapely.geometry import box

from fem import Displacement, ElasticModel, Fixed, NeoHookean, SolverOptions, mesh_polygon, solve
from fem.io import plot_deformed, write_result, write_vtu


def test_vtu_round_trip_and_png(tmp_path):
    mesh = mesh_polygon(box(0, 0, 2, 1), size=0.3, regions={"half": box(0, 0, 1, 1)})
    bottom = mesh.nodes_where(lambda x, y: np.isclose(y, 0))
    top = mesh.nodes_where(lambda x, y: np.isclose(y, 1))
    res = solve(ElasticModel(mesh, NeoHookean()), [Fixed(bottom), Displacement(top, (0.3, 0.5))],
                options=SolverOptions(steps=2))
    paths = write_result(tmp_path / "vtu", res)
    assert len(paths) == 3
    back = meshio.read(paths[-1])
    assert np.allclose(back.points[:, :2], mesh.points)
    assert np.array_equal(back.cells_dict["triangle"], mesh.triangles)
    assert np.allclose(back.point_data["displacement"][:, :2], res.displacement)
    assert back.cell_data["set:half"][0].sum() == len(mesh.element_sets["half"])
    one = write_vtu(tmp_path / "one.vtu", mesh)
    assert "displacement" not in meshio.read(one).point_data
    png = plot_deformed(tmp_path / "deformed.png", mesh, res.displacement, title="test")
    image = imread(png)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert image[..., :3].std() > 0.01  # something was drawn


def test_a_writer_that_fails_leaves_the_previous_file_and_no_temporary(tmp_path):
    import matplotlib.pyplot as plt
    import pytest

    from fem.io import atomic_path, save_figure

    mesh = mesh_polygon(box(0, 0, 2, 1), size=0.5)
    first = write_vtu(tmp_path / "a.vtu", mesh)
    before = first.read_bytes()
    with pytest.raises(ValueError, match="displacement has shape"):  # fails before writing anything
        write_vtu(tmp_path / "a.vtu", mesh, np.zeros((3, 2)))
    with pytest.raises(RuntimeError, match="killed"), atomic_path(tmp_path / "a.vtu") as tmp:
        assert tmp.suffix == ".vtu" and tmp.parent == tmp_path
        meshio.write(tmp, meshio.read(first))
        tmp.write_bytes(tmp.read_bytes()[:100])  # half written, as a killed writer leaves it
        raise RuntimeError("killed")
    assert first.read_bytes() == before
    fig = plt.figure()
    with pytest.raises(ValueError):  # a negative dpi: savefig fails part-way
        save_figure(fig, tmp_path / "b.png", dpi=-5)
    assert not plt.fignum_exists(fig.number)  # closed even so
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.vtu"]
    # and a writer that succeeds replaces the file
    write_vtu(tmp_path / "a.vtu", mesh, np.full((mesh.n_nodes, 2), 0.5))
    assert np.allclose(meshio.read(tmp_path / "a.vtu").point_data["displacement"][:, :2], 0.5)
