"""The geometry rounds the same on every CPU (models.portable)."""

import math

import numpy as np

from models import portable as pf

# Run in a fresh process: the digests of what the docking solve starts from, for both tabs and a
# spherical module outline (planar chart, sphere projection, solid, jigsaw curve).
_GEOMETRY_DIGEST = """
import hashlib, numpy as np
from models.docking import DockingParams, build_mechanism, mesh_mechanism, wire_forces
from models.lattice import Design
from models.solids import make_solid
from models.curves import JigsawCurve
from models.topology import build_topology
p = DockingParams()
parts = []
for position in ("upper", "lower"):
    mech = build_mechanism(Design.uniform(), position, p.mechanism)
    mesh = mesh_mechanism(mech, p.mesh_size, p.element_order)
    parts += [mech.tab.outline, np.asarray(mech.region.exterior.coords), mech.markers, mech.u_des,
              mech.wire_ends, mesh.points, wire_forces(p.current, mech.wire_lengths, p.sma, p.wire_gains)]
    parts += [np.asarray(ring.coords) for ring in mech.region.interiors]
module = build_topology(make_solid("truncated_octahedron", 40.0), JigsawCurve(40.0)).modules[0]
parts += [module.spherical, module.planar]
print(hashlib.sha1(b"".join(np.ascontiguousarray(a, dtype=float).tobytes() for a in parts)).hexdigest())
"""


def test_the_docking_geometry_has_the_same_bits_under_an_older_cpus_blas_and_simd(older_cpu_environment,
                                                                                   python_output):
    """Past a snap-through a last bit decides the crushed state (docs/docking.md). The tabs, the lattice's
    region, the markers, u_des, the wires, the mesh, and a spherical module outline, computed with this
    machine's BLAS kernels and numpy SIMD code and with an older CPU's, must agree bit for bit. With numpy's
    `@` and per-CPU `arccos` / `arctan2` / `tan` they did not on this machine (an AVX-512 EPYC): the region
    changed under Nehalem's BLAS kernels, and the tab's tips under numpy's baseline code."""
    digests = [python_output(_GEOMETRY_DIGEST, extra) for extra in ({}, older_cpu_environment)]
    assert len(digests[0]) == 40 and digests[0] == digests[1], (digests, older_cpu_environment)


def test_products_match_numpys_to_rounding():
    rng = np.random.default_rng(1)
    a, b, m = rng.normal(size=(50, 3)), rng.normal(size=3), rng.normal(size=(2, 3))
    np.testing.assert_allclose(pf.dot(a, b), a @ b, rtol=0, atol=1e-14)
    np.testing.assert_allclose(pf.norm(a), np.linalg.norm(a, axis=1), rtol=1e-15)
    np.testing.assert_allclose(pf.transform(a, m), a @ m.T, rtol=0, atol=1e-14)
    np.testing.assert_allclose(pf.norm(pf.unit(a)), 1.0, rtol=1e-15)
    assert isinstance(pf.norm(b), float) and math.isclose(pf.norm(b), float(np.linalg.norm(b)), rel_tol=1e-15)


def test_angles_are_the_c_librarys_elementwise_with_the_input_shape():
    x = np.linspace(-0.99, 0.99, 12).reshape(3, 4)
    np.testing.assert_allclose(pf.arccos(x), np.arccos(x), rtol=1e-15)
    np.testing.assert_allclose(pf.tan(x), np.tan(x), rtol=1e-15)
    np.testing.assert_allclose(pf.arctan2(x, x[::-1]), np.arctan2(x, x[::-1]), rtol=1e-15)
    assert pf.arccos(x).shape == (3, 4) and pf.arccos(x).dtype == float
    # Quadrants and the closed forms: atan2(1, -1) = 3 pi / 4, acos(-1) = pi.
    assert pf.arctan2(1.0, -1.0) == math.atan2(1.0, -1.0) and math.isclose(pf.arctan2(1.0, -1.0), 0.75 * math.pi)
    assert pf.arccos(-1.0) == math.pi and np.ndim(pf.arccos(-1.0)) == 0
