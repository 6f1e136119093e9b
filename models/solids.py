"""Base solids: the five Platonic solids and Archimedean solids, scaled to edge length `a`.

Each solid is built from its classic vertex coordinates; the faces come from
the convex hull, with coplanar hull triangles merged into polygons whose
vertices run counter-clockwise seen from outside.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.spatial import ConvexHull

from models import portable as pf
from models.errors import ParameterError, check_range

_GOLDEN = (1.0 + np.sqrt(5.0)) / 2.0
_COPLANAR_TOL = 1e-9


def _signed_perms(base: tuple[float, float, float], even_only: bool = False) -> np.ndarray:
    perms = set()
    for perm in itertools.permutations(range(3)):
        parity = sum(1 for i, j in itertools.combinations(perm, 2) if i > j) % 2
        if even_only and parity:
            continue
        for signs in itertools.product((1.0, -1.0), repeat=3):
            perms.add(tuple(s * base[p] for s, p in zip(signs, perm)))
    return np.array(sorted(perms))


def _cyclic(base: tuple[float, float, float]) -> np.ndarray:
    return _signed_perms(base, even_only=True)


_VERTICES = {
    "tetrahedron": lambda: np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float),
    "cube": lambda: _signed_perms((1.0, 1.0, 1.0)),
    "octahedron": lambda: _signed_perms((1.0, 0.0, 0.0)),
    "dodecahedron": lambda: np.vstack([_signed_perms((1.0, 1.0, 1.0)),
                                       _cyclic((0.0, 1.0 / _GOLDEN, _GOLDEN))]),
    "icosahedron": lambda: _cyclic((0.0, 1.0, _GOLDEN)),
    "cuboctahedron": lambda: _signed_perms((1.0, 1.0, 0.0)),
    "truncated_octahedron": lambda: _signed_perms((0.0, 1.0, 2.0)),
    "icosidodecahedron": lambda: np.vstack([_signed_perms((0.0, 0.0, _GOLDEN)),
                                            _cyclic((0.5, _GOLDEN / 2, _GOLDEN**2 / 2))]),
}

PLATONIC = ("tetrahedron", "cube", "octahedron", "dodecahedron", "icosahedron")
ARCHIMEDEAN = ("cuboctahedron", "truncated_octahedron", "icosidodecahedron")
SOLIDS = PLATONIC + ARCHIMEDEAN


@dataclass(frozen=True)
class Solid:
    """A convex uniform polyhedron centred at the origin.

    vertices: (V, 3) positions in mm; every vertex lies on the circumscribed sphere.
    faces: for each face, its vertex indices counter-clockwise seen from outside.
    """

    name: str
    edge: float
    vertices: np.ndarray
    faces: tuple[tuple[int, ...], ...]

    @property
    def radius(self) -> float:
        """Circumradius R (mm)."""
        return pf.norm(self.vertices[0])

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def face_centre(self, k: int) -> np.ndarray:
        """Centroid of face k's vertices (mm); for a regular face, its centre."""
        return self.vertices[list(self.faces[k])].mean(axis=0)

    def face_types(self) -> tuple[int, ...]:
        """Edges per face; an Archimedean solid has two or more module types."""
        return tuple(len(f) for f in self.faces)

    def neighbours(self) -> dict[tuple[int, int], tuple[int, int]]:
        """(face, edge slot) -> (neighbour face, its edge slot) across that edge."""
        owner = {}
        for f, face in enumerate(self.faces):
            for k in range(len(face)):
                owner[(face[k], face[(k + 1) % len(face)])] = (f, k)
        # The neighbour runs the shared edge the other way round.
        return {fk: owner[(b, a)] for (a, b), fk in owner.items()}


@cache
def _unit_solid(name: str) -> tuple[np.ndarray, tuple[tuple[int, ...], ...]]:
    v = np.asarray(_VERTICES[name](), dtype=float)
    hull = ConvexHull(v)
    # Merge coplanar hull triangles: group by the hull's facet plane equation.
    groups: dict[tuple, set[int]] = {}
    planes = []
    for simplex, eq in zip(hull.simplices, hull.equations):
        for i, p in enumerate(planes):
            if np.allclose(p, eq, atol=_COPLANAR_TOL * 10):
                groups[i].update(simplex.tolist())
                break
        else:
            planes.append(eq)
            groups[len(planes) - 1] = set(simplex.tolist())
    faces = []
    for i, idx in groups.items():
        normal = planes[i][:3]
        idx = np.array(sorted(idx))
        c = v[idx].mean(axis=0)
        u = pf.unit(v[idx[0]] - c)
        w = np.cross(normal, u)
        ang = pf.arctan2(pf.dot(v[idx] - c, w), pf.dot(v[idx] - c, u))
        faces.append(tuple(int(j) for j in idx[np.argsort(ang)]))
    # Deterministic face order: by the face centre's direction.
    centres = np.array([v[list(f)].mean(axis=0) for f in faces])
    order = np.lexsort(np.round(centres, 9).T[::-1])
    faces = [faces[i] for i in order]
    edge_len = min(pf.norm(v[f[0]] - v[f[1]]) for f in faces)
    return v / edge_len, tuple(faces)


def make_solid(name: str, edge: float) -> Solid:
    """The named base solid with edge length `edge` (mm)."""
    if name not in _VERTICES:
        raise ParameterError("solid", name, "one of " + ", ".join(SOLIDS))
    check_range("edge", edge, 0.0, np.inf, lo_open=True, hi_open=True)
    v, faces = _unit_solid(name)
    return Solid(name=name, edge=float(edge), vertices=v * edge, faces=faces)
