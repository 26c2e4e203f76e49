"""A garment as backend-neutral numpy arrays: the simulated proxy, its constraints, the render map.

Lengths are in metres, masses in kilograms. Distance constraints (stretch edges, bending pairs)
are stored graph-coloured: constraints of one colour share no vertex, so a solver may project a
colour in parallel and still get the same numbers as projecting it in order.
"""

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra


@dataclass
class RenderMesh:
    """The mesh that is written and drawn: each vertex a fixed blend of proxy vertices.

    Vertices on a UV seam appear once per UV, with the same blend, so the proxy stays welded.
    """

    faces: np.ndarray  # (R_faces, 3) int32
    uvs: np.ndarray  # (R, 2) float32
    index: np.ndarray  # (R, k) int32 proxy vertices
    weight: np.ndarray  # (R, k) float64, rows sum to 1

    @property
    def n_vertices(self) -> int:
        return self.index.shape[0]

    def positions(self, proxy: np.ndarray) -> np.ndarray:
        """Render vertices (..., R, 3) from proxy positions (..., V, 3)."""
        gathered = proxy[..., self.index, :]
        return np.einsum("...rkc,rk->...rc", gathered, self.weight)


@dataclass
class GarmentMesh:
    rest: np.ndarray  # (V, 3) rest positions (the fitted, unstretched garment)
    faces: np.ndarray  # (T, 3) int32
    inv_mass: np.ndarray  # (V,) 0 = moved only by its attachment
    stretch: np.ndarray  # (E, 2) int32 edges, sorted by colour
    stretch_rest: np.ndarray  # (E,)
    stretch_colours: np.ndarray  # (C + 1,) offsets of each colour in `stretch`
    bend: np.ndarray  # (B, 2) int32 vertices opposite each interior edge, sorted by colour
    bend_rest: np.ndarray  # (B,)
    bend_colours: np.ndarray  # (D + 1,)
    limit: np.ndarray  # (L, 2) int32 vertex pairs a few edges apart, sorted by colour
    limit_length: np.ndarray  # (L,) their rest distance along the surface: they may not exceed it
    limit_colours: np.ndarray  # (L + 1,)
    attach_vertex: np.ndarray  # (A,) int32, each vertex at most once
    attach_joint: np.ndarray  # (A,) int32 skeleton joint carrying it
    attach_offset: np.ndarray  # (A, 3) rest position in that joint's frame (metres)
    tether_vertex: np.ndarray  # (N,) int32 free vertices, each at most once
    tether_anchor: np.ndarray  # (N,) int32 the nearest attached vertex over the surface
    tether_length: np.ndarray  # (N,) geodesic rest distance times (1 + slack)
    render: RenderMesh

    @property
    def n_vertices(self) -> int:
        return self.rest.shape[0]


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) sorted vertex pairs of every triangle edge, each once, in a stable order."""
    return edge_face_counts(faces)[0]


def edge_face_counts(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """unique_edges(faces) and how many triangles share each (1: an open border)."""
    pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    pairs = np.sort(pairs, axis=1)
    edges, count = np.unique(pairs, axis=0, return_counts=True)
    return edges.astype(np.int32), count


def bending_pairs(faces: np.ndarray) -> np.ndarray:
    """(B, 2) the two vertices opposite each edge shared by exactly two triangles."""
    corners = [(0, 1, 2), (1, 2, 0), (2, 0, 1)]
    edge = np.concatenate([np.sort(faces[:, [a, b]], axis=1) for a, b, _ in corners])
    opposite = np.concatenate([faces[:, c] for _, _, c in corners])
    order = np.lexsort((edge[:, 1], edge[:, 0]))
    edge, opposite = edge[order], opposite[order]
    _, first, count = np.unique(edge, axis=0, return_index=True, return_counts=True)
    first = first[count == 2]  # interior edges; border (1) and non-manifold (>2) have none
    pairs = np.stack([opposite[first], opposite[first + 1]], axis=1)
    return np.sort(pairs, axis=1).astype(np.int32)


def colour_constraints(pairs: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Greedy colouring: (order into `pairs`, colour offsets) so no colour shares a vertex.

    Setup only (one pass over the constraints); the order is deterministic.
    """
    used = [0] * n_vertices  # bit c set: the vertex is in a colour-c constraint
    colour = np.empty(len(pairs), dtype=np.int64)
    for k, (a, b) in enumerate(pairs.tolist()):
        taken = used[a] | used[b]
        c = (~taken & (taken + 1)).bit_length() - 1  # lowest clear bit
        colour[k] = c
        used[a] |= 1 << c
        used[b] |= 1 << c
    order = np.argsort(colour, kind="stable")
    counts = np.bincount(colour, minlength=1)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return order, offsets


def lumped_masses(rest: np.ndarray, faces: np.ndarray, density: float) -> np.ndarray:
    """Per-vertex mass: a third of each adjacent triangle's area times the areal density."""
    tri = rest[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    mass = np.zeros(len(rest))
    np.add.at(mass, faces.ravel(), np.repeat(area / 3.0, 3))
    return mass * density


def geodesic_tethers(
    rest: np.ndarray, edges: np.ndarray, anchors: np.ndarray, slack: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Long-range attachments: each vertex reachable from an anchor, tied to its nearest one.

    Distances run along the given pairs (edges, plus bending pairs for shortcuts across
    quads): an upper bound of the surface geodesic a little above it, so a garment at rest
    never violates them. Returns (vertex, anchor, max length).
    """
    n = len(rest)
    if len(anchors) == 0:
        empty = np.zeros(0, np.int32)
        return empty, empty, np.zeros(0)
    length = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    graph = coo_matrix(
        (
            np.concatenate([length, length]),
            (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]]),
        ),
        shape=(n, n),
    ).tocsr()
    dist, _, source = dijkstra(graph, indices=anchors, min_only=True, return_predecessors=True)
    is_anchor = np.zeros(n, bool)
    is_anchor[anchors] = True
    vertex = np.flatnonzero(np.isfinite(dist) & ~is_anchor)
    return (
        vertex.astype(np.int32),
        source[vertex].astype(np.int32),
        dist[vertex] * (1.0 + slack),
    )


def long_range_limits(rest: np.ndarray, paths: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(pairs, max lengths) from vertex paths: the ends and the summed rest length between."""
    pairs, lengths = [np.zeros((0, 2), np.int32)], [np.zeros(0)]
    for path in paths:
        path = np.asarray(path, np.int64)
        path = path[path[:, 0] != path[:, -1]] if path.size else path  # ends welded together
        if path.size == 0:
            continue
        seg = np.linalg.norm(rest[path[:, 1:]] - rest[path[:, :-1]], axis=-1).sum(axis=1)
        pairs.append(np.sort(path[:, [0, -1]], axis=1).astype(np.int32))
        lengths.append(seg)
    pairs, lengths = np.concatenate(pairs), np.concatenate(lengths)
    # The same ends reached along two paths: the shorter path binds.
    order = np.lexsort((lengths, pairs[:, 1], pairs[:, 0]))
    pairs, lengths = pairs[order], lengths[order]
    first = np.ones(len(pairs), bool)
    first[1:] = np.any(pairs[1:] != pairs[:-1], axis=1)
    return pairs[first], lengths[first]


def subdivide(faces: np.ndarray, face_uvs: np.ndarray, n_vertices: int) -> RenderMesh:
    """One level of midpoint subdivision (4 triangles per face) as a render map of the proxy.

    face_uvs (T, 3, 2) are per corner, so seams may cut the UV chart anywhere.
    """
    t = len(faces)
    corner_pairs = [(0, 1), (1, 2), (2, 0)]
    # Render "points": proxy vertex v -> key (v, v); edge midpoint (a, b) -> key (min, max).
    keys = np.empty((t, 6, 2), np.int64)
    uvs = np.empty((t, 6, 2))
    for c in range(3):
        keys[:, c] = faces[:, [c, c]]
        uvs[:, c] = face_uvs[:, c]
    for m, (a, b) in enumerate(corner_pairs):
        keys[:, 3 + m] = np.sort(faces[:, [a, b]], axis=1)
        uvs[:, 3 + m] = 0.5 * (face_uvs[:, a] + face_uvs[:, b])
    # A render vertex is a (point, uv) pair: seams duplicate points, never merge different UVs.
    uv_key = np.round(uvs * 2**20).astype(np.int64)
    table = np.concatenate([keys, uv_key], axis=2).reshape(-1, 4)
    unique, inverse = np.unique(table, axis=0, return_inverse=True)
    inverse = inverse.reshape(t, 6)
    first = np.zeros(len(unique), np.int64)
    first[inverse.ravel()[::-1]] = np.arange(t * 6)[::-1]
    render_uvs = uvs.reshape(-1, 2)[first]
    index = unique[:, :2].astype(np.int32)
    weight = np.full(index.shape, 0.5)
    v0, v1, v2, m01, m12, m20 = (inverse[:, i] for i in range(6))
    render_faces = np.concatenate(
        [
            np.stack([v0, m01, m20], 1),
            np.stack([m01, v1, m12], 1),
            np.stack([m20, m12, v2], 1),
            np.stack([m01, m12, m20], 1),
        ]
    ).astype(np.int32)
    if index.max(initial=0) >= n_vertices:
        raise ValueError("face index beyond the proxy's vertices")
    return RenderMesh(render_faces, render_uvs.astype(np.float32), index, weight)


def build_garment_mesh(
    rest: np.ndarray,
    faces: np.ndarray,
    face_uvs: np.ndarray,
    attach_vertex: np.ndarray,
    attach_joint: np.ndarray,
    attach_offset: np.ndarray,
    density: float = 0.15,
    tether_slack: float = 0.02,
    pin_attachments: bool = False,
    limit_paths: list[np.ndarray] | None = None,
) -> GarmentMesh:
    """Derive constraints, masses and the render map from a welded proxy mesh (metres).

    With `pin_attachments` the attached vertices get zero inverse mass (moved only by their
    joints); otherwise they keep their mass and a solver pulls them with a soft constraint.
    `limit_paths`: vertex paths (arrays (n, k + 1), one array per k) along mesh edges; each
    path's ends may be no farther apart than the path's rest length. These coarse stretch
    limits carry loads across many edges at once, where edge-by-edge sweeps converge slowly.
    """
    rest = np.asarray(rest, np.float64)
    faces = np.asarray(faces, np.int32)
    n = len(rest)
    edges = unique_edges(faces)
    order, stretch_colours = colour_constraints(edges, n)
    edges = edges[order]
    bends = bending_pairs(faces)
    border, bend_colours = colour_constraints(bends, n)
    bends = bends[border]
    mass = lumped_masses(rest, faces, density)
    inv_mass = np.where(mass > 0, 1.0 / np.maximum(mass, 1e-12), 0.0)
    attach_vertex = np.asarray(attach_vertex, np.int32)
    if len(np.unique(attach_vertex)) != len(attach_vertex):
        raise ValueError("a vertex is attached twice")
    if pin_attachments:
        inv_mass[attach_vertex] = 0.0
    limit, limit_length = long_range_limits(rest, limit_paths or [])
    lorder, limit_colours = colour_constraints(limit, n)
    limit, limit_length = limit[lorder], limit_length[lorder]
    tv, ta, tl = geodesic_tethers(rest, np.concatenate([edges, bends]), attach_vertex, tether_slack)

    def lengths(pairs: np.ndarray) -> np.ndarray:
        return np.linalg.norm(rest[pairs[:, 0]] - rest[pairs[:, 1]], axis=1)

    return GarmentMesh(
        rest=rest,
        faces=faces,
        inv_mass=inv_mass,
        stretch=edges,
        stretch_rest=lengths(edges),
        stretch_colours=stretch_colours,
        bend=bends,
        bend_rest=lengths(bends),
        bend_colours=bend_colours,
        limit=limit,
        limit_length=limit_length,
        limit_colours=limit_colours,
        attach_vertex=attach_vertex,
        attach_joint=np.asarray(attach_joint, np.int32),
        attach_offset=np.asarray(attach_offset, np.float64).reshape(-1, 3),
        tether_vertex=tv,
        tether_anchor=ta,
        tether_length=tl,
        render=subdivide(faces, face_uvs, n),
    )


def edge_strain(positions: np.ndarray, edges: np.ndarray, rest_length: np.ndarray) -> np.ndarray:
    """Relative stretch (length / rest - 1) of each edge, (..., E)."""
    d = positions[..., edges[:, 0], :] - positions[..., edges[:, 1], :]
    return np.linalg.norm(d, axis=-1) / rest_length - 1.0
