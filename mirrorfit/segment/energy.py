"""The energy of eq. 7 over a set of pixels, minimised by one PyMaxflow graph cut.

The pixels to label ("nodes") may be every pixel of an image (the coarse solve) or a narrow
band of it (the refinement); the others keep fixed labels, and their pairwise terms with
nodes become unaries. A pairwise term E(a_p, a_q) of the learned N table is split exactly
(Kolmogorov and Zabih 2004) into unaries and one edge of weight
E(0,1) + E(1,0) - E(0,0) - E(1,1), clipped at zero to stay submodular.
"""

import time
from dataclasses import dataclass

import maxflow
import numpy as np

from mirrorfit.segment.config import SegmentConfig
from mirrorfit.segment.features import DIRECTIONS, FrameFeatures

# A band pixel's category in `solve`: its fixed label (0, 1), a node, or outside the image.
_NODE, _OUTSIDE = 2, 3


@dataclass
class LevelTables:
    """One scale's tables turned into what a solve needs: differences F - B and edge parts."""

    colour: np.ndarray  # (n_colour,) C[1] - C[0], weighted
    gradient: np.ndarray  # (n_gradient,)
    motion: np.ndarray  # (2 * n_motion,): [a_t-1 * n_motion + bin]
    temporal: np.ndarray  # (4,): [a_t-1 * 2 + a_t-2]
    prior: float
    edge: np.ndarray  # (n_diff,) weight of the cut between a background p and a person q
    edge_p: np.ndarray  # (n_diff,) added to p's F - B when the edge is in the graph
    edge_q: np.ndarray  # (n_diff,) added to q's F - B
    fixed_q: np.ndarray  # (2, n_diff) p's F - B when q is fixed to label [l_q]
    fixed_p: np.ndarray  # (2, n_diff) q's F - B when p is fixed to label [l_p]
    use: dict

    def pair_tables(self, dy: int, dx: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lookups of the pairs in direction (dy, dx), by [category * n_diff + bin]: the
        unary on node p from its neighbour q = p + (dy, dx), the unary on node q from its
        neighbour p, and the edge weight; diagonal pairs count 1 / sqrt(2)."""
        key = (dy, dx)
        if key not in self._pairs:
            scale = np.float32(1.0 if dy == 0 or dx == 0 else 1.0 / np.sqrt(2.0))
            zero = np.zeros_like(self.edge)
            to_p = np.concatenate([self.fixed_q[0], self.fixed_q[1], self.edge_p, zero])
            to_q = np.concatenate([self.fixed_p[0], self.fixed_p[1], self.edge_q, zero])
            self._pairs[key] = (scale * to_p, scale * to_q, scale * self.edge)
        return self._pairs[key]

    def __post_init__(self) -> None:
        self._pairs: dict = {}

    @classmethod
    def build(cls, tables: dict, config: SegmentConfig) -> "LevelTables":
        use = {t: config.uses(t) for t in "CNGMT"}
        use["prior"] = config.use_prior
        c = tables["C"][1] - tables["C"][0]
        g = tables["G"][1] - tables["G"][0]
        m = (tables["M"][1] - tables["M"][0]).reshape(-1)
        t = (tables["T"][1] - tables["T"][0]).reshape(-1)
        n = tables["N"] * config.sigma_n
        e00, e01, e10, e11 = n[0, 0], n[0, 1], n[1, 0], n[1, 1]
        return cls(
            colour=(config.sigma_c * c).astype(np.float32),
            gradient=(config.sigma_g * g).astype(np.float32),
            motion=(config.sigma_m * m).astype(np.float32),
            temporal=(config.sigma_t * t).astype(np.float32),
            prior=float(tables["prior"][1] - tables["prior"][0]),
            edge=np.maximum(e01 + e10 - e00 - e11, 0).astype(np.float32),
            edge_p=(e10 - e00).astype(np.float32),
            edge_q=(e11 - e10).astype(np.float32),
            fixed_q=np.stack([e10 - e00, e11 - e01]).astype(np.float32),
            fixed_p=np.stack([e01 - e00, e11 - e10]).astype(np.float32),
            use=use,
        )


def unary(
    lt: LevelTables,
    feats: FrameFeatures,
    pix: np.ndarray,
    prev_gray: np.ndarray | None,
    prev1: np.ndarray | None,
    prev2: np.ndarray | None,
    shape: np.ndarray | None = None,
) -> np.ndarray:
    """F - B cost of the pixels `pix` (flat indices into the image of `feats`).

    prev_gray: the previous frame's gray image (for M), or None.
    shape: an extra F - B cost per pixel of the image (the shape prior), or None.
    """
    cost = np.zeros(len(pix), np.float32)
    if shape is not None:
        cost += shape.ravel()[pix]
    if lt.use["C"]:
        cost += lt.colour[feats.colour_at(pix)]
    if lt.use["G"]:
        cost += lt.gradient[feats.gradient_at(pix)]
    n_motion = len(lt.motion) // 2
    if lt.use["M"] and prev1 is not None and prev_gray is not None:
        motion = feats.motion_at(prev_gray, pix)
        cost += lt.motion[prev1.ravel()[pix].astype(np.int32) * n_motion + motion]
    if lt.use["T"] and prev2 is not None:
        cost += lt.temporal[prev1.ravel()[pix].astype(np.int32) * 2 + prev2.ravel()[pix]]
    elif lt.use["prior"]:
        cost += lt.prior
    return cost


def solve(
    lt: LevelTables,
    feats: FrameFeatures,
    nodes: np.ndarray,
    fixed: np.ndarray,
    cost: np.ndarray,
    connectivity: int,
    seconds: dict[str, float] | None = None,
    graph: "maxflow.GraphFloat | None" = None,
) -> np.ndarray:
    """Labels (0/1, uint8) of the image: `fixed` outside the bool mask `nodes`, cut inside.

    cost: the F - B unaries of the node pixels, in the order of np.flatnonzero(nodes).
    graph: a PyMaxflow graph to reset and reuse (its memory stays allocated: building a
    new graph per solve costs more than the cut), or None for a new one.
    """
    h, w = nodes.shape
    if nodes.all():
        return _solve_grid(lt, feats, cost.reshape(h, w), connectivity, seconds, graph)
    labels = fixed.copy()
    n = int(np.count_nonzero(nodes))
    if n == 0:
        return labels
    # Where a node lies on the image's border, everything is in the coordinates of the image
    # padded by one pixel all round, so that every neighbour of a node is an index into it
    # (the padding: "outside"); otherwise (the usual band, well inside its box) the image's
    # own coordinates do, and the padded copies are saved.
    pad = int(nodes[0].any() or nodes[-1].any() or nodes[:, 0].any() or nodes[:, -1].any())
    wp = w + 2 * pad
    if pad:
        category = np.full((h + 2, wp), _OUTSIDE, np.uint8)
        category[1:-1, 1:-1] = fixed  # 0, 1: a fixed label
        category[1:-1, 1:-1][nodes] = _NODE
    else:
        category = fixed.astype(np.uint8)  # a copy
        category[nodes] = _NODE
    category = category.ravel()
    pix = np.flatnonzero(category == _NODE)
    index = np.zeros(len(category), np.int32)
    index[pix] = np.arange(n, dtype=np.int32)
    cost = cost.astype(np.float64)
    edges_i, edges_j, edges_w = [], [], []
    if lt.use["N"]:
        packed = feats.q.pack(feats.hue, feats.sat, feats.gray, pad=pad)
        for dy, dx in DIRECTIONS[: 2 if connectivity == 4 else 4]:
            to_p, to_q, edge = lt.pair_tables(dy, dx)
            offset = dy * wp + dx
            # Each node p and its neighbour q = p + offset: the pair's unaries on p.
            q = pix + offset
            d_pq = feats.q.difference_packed(packed, pix, q)
            c_q = category[q]
            cost += to_p[c_q.astype(np.int32) * len(edge) + d_pq]
            # Each node q and its neighbour p = q - offset: the pair's unaries on q.
            p = pix - offset
            d_pq_back = feats.q.difference_packed(packed, p, pix)
            cost += to_q[category[p].astype(np.int32) * len(edge) + d_pq_back]
            # One edge per pair of nodes whose cut costs something.
            weight = edge[d_pq]
            cut = (c_q == _NODE) & (weight > 0)
            edges_i.append(np.flatnonzero(cut))
            edges_j.append(index[q[cut]])
            edges_w.append(weight[cut])
    t0 = time.thread_time()
    n_edges = sum(len(e) for e in edges_i)
    graph = _fresh(graph, n, n_edges)
    graph.add_nodes(n)  # ids 0..n-1
    ids = np.arange(n)
    if n_edges:
        weights = np.concatenate(edges_w).astype(np.float64)
        graph.add_edges(np.concatenate(edges_i), np.concatenate(edges_j), weights, 0 * weights)
    # A person pixel ends on the sink side and pays the source capacity.
    graph.add_grid_tedges(ids, np.maximum(cost, 0), np.maximum(-cost, 0))
    t1 = time.thread_time()
    graph.maxflow()
    person = graph.get_grid_segments(ids)
    labels[nodes] = person
    if seconds is not None:
        t2 = time.thread_time()
        seconds["graph"] = seconds.get("graph", 0.0) + t1 - t0
        seconds["maxflow"] = seconds.get("maxflow", 0.0) + t2 - t1
        seconds["nodes"] = seconds.get("nodes", 0.0) + n
    return labels


def _fresh(graph, n_nodes: int, n_edges: int):
    """An empty graph: `graph` reset, or a new one sized for the nodes and edges."""
    if graph is None:
        return maxflow.Graph[float](n_nodes, n_edges)
    graph.reset()
    return graph


def _structure(dy: int, dx: int) -> np.ndarray:
    """PyMaxflow's grid structure of one edge from a pixel to its neighbour (dy, dx)."""
    structure = np.zeros((3, 3), np.float64)
    structure[1 + dy, 1 + dx] = 1
    return structure


def _solve_grid(
    lt: LevelTables,
    feats: FrameFeatures,
    cost: np.ndarray,
    connectivity: int,
    seconds: dict[str, float] | None,
    graph=None,
) -> np.ndarray:
    """`solve` where every pixel of the image is a node: the graph is a grid, built by
    PyMaxflow's grid calls from dense per-direction weight images."""
    h, w = cost.shape
    cost = cost.astype(np.float64)
    edges = []
    for dy, dx in DIRECTIONS[: 2 if connectivity == 4 else 4] if lt.use["N"] else ():
        scale = 1.0 if dy == 0 or dx == 0 else 1.0 / np.sqrt(2.0)
        diff, p, q = feats.difference_dense(dy, dx)
        cost[p] += scale * lt.edge_p[diff]
        cost[q] += scale * lt.edge_q[diff]
        weights = np.zeros((h, w), np.float64)
        weights[p] = scale * lt.edge[diff]
        edges.append((weights, _structure(dy, dx)))
    t0 = time.thread_time()
    graph = _fresh(graph, h * w, len(edges) * h * w)
    ids = graph.add_grid_nodes((h, w))
    for weights, structure in edges:
        graph.add_grid_edges(ids, weights=weights, structure=structure, symmetric=False)
    graph.add_grid_tedges(ids, np.maximum(cost, 0), np.maximum(-cost, 0))
    t1 = time.thread_time()
    graph.maxflow()
    labels = graph.get_grid_segments(ids).astype(np.uint8)
    if seconds is not None:
        t2 = time.thread_time()
        seconds["graph"] = seconds.get("graph", 0.0) + t1 - t0
        seconds["maxflow"] = seconds.get("maxflow", 0.0) + t2 - t1
        seconds["nodes"] = seconds.get("nodes", 0.0) + h * w
    return labels
