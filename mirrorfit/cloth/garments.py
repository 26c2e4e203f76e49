"""Garments sewn to fit a body: a T-shirt and a dress, as front and back panels.

A panel is the garment's outline seen from the front in the body's bind pose, cut from a
regular grid (the proxy's resolution): the silhouette of the torso and shoulder capsules (and
the upper arms up to the sleeve length), widened by the ease, less the openings (neck, hem,
cuffs or armholes). Front and back share the vertices along the outline except at openings:
those are the seams. Each panel is first lifted onto the front (back) of the body's offset
surface, then relaxed: a membrane shrink (uniform Laplacian) against a push-out from the
capsules, so the shell hugs the body at `ease_cm` and bridges its hollows. The dress's skirt
is held on a flared elliptic cone lofted from the waist instead. All in centimetres here;
the GarmentMesh comes out in metres.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy import ndimage
from scipy.spatial import cKDTree

from mirrorfit.cloth.capsules import Capsules, contact_give
from mirrorfit.cloth.mesh import GarmentMesh, build_garment_mesh, edge_face_counts
from mirrorfit.cloth.params import SolverParams
from mirrorfit.config import from_dict, read_toml
from mirrorfit.errors import ConfigError
from mirrorfit.skeleton.roles import find_roles, require_roles

KINDS = ("tshirt", "dress")
REFERENCE_STATURE_CM = 175.0
# Joints each garment is cut around (beyond what the body itself needs).
NEEDED_ROLES = {
    "tshirt": ("hips", "chest", "upper_arm_l", "upper_arm_r", "forearm_l", "forearm_r"),
    "dress": (
        "hips",
        "chest",
        "upper_arm_l",
        "upper_arm_r",
        "forearm_l",
        "forearm_r",
        "thigh_l",
        "thigh_r",
        "shin_l",
        "shin_r",
    ),
}
TORSO_PARTS = ("torso", "shoulder_l", "shoulder_r")
LIMIT_STRIDES = (4, 10)  # long-range stretch limits span this many grid edges
BORDER_STRIDES = (2, 5)  # ... and this many edges along hems, cuffs and necklines
TANGENT_RELAX, SHRINK_RELAX = 0.5, 0.25  # fitting: smoothing along and across the surface
MIN_EDGE = 0.5  # proxy edges shorter than this fraction of the resolution are welded shut
ARMPIT_CLOSE_CM = 3.0  # the outline's notch between arm and torso is rounded this much
CUT_ARMPIT_WEDGE = False
# Open cell kinds (0 = outside the outline: a seam).
SEAM, NECK, HEM, CUFF = 0, 1, 2, 3


@dataclass
class GarmentConfig:
    """A garment cut to the body. Lengths are cm for a 175 cm body and scale with its size."""

    kind: str = "tshirt"  # tshirt or dress
    resolution_cm: float = 1.25  # edge length of the simulated proxy (the render mesh halves it)
    ease_cm: float = 3.5  # rest gap between the garment and the collision capsules
    hem_cm: float = 6.0  # tshirt: hem below the hips joint; dress: hem above the knees
    sleeve_length: float = 0.35  # fraction of the upper arm covered; 0 = sleeveless
    sleeve_ease_cm: float = 5.0  # extra width of the sleeves at the cuff
    neck_width_cm: float = 8.0  # half width of the neck opening
    neck_drop_front_cm: float = 7.0  # depth of the neckline below the neck joint, front
    neck_drop_back_cm: float = 2.5  # and back
    waist: float = 0.35  # dress: waist line as a fraction of hips -> chest
    flare_deg: float = 14.0  # dress: skirt flare from the waist (widened to clear the hips)
    density_kg_m2: float = 0.15  # areal density (a cotton jersey)
    tether_slack: float = 0.04  # long-range tethers allow this much stretch
    collar: bool = True  # attach the neckline (its back and sides)
    collar_front: bool = False  # ... and its front (a forearm across the chest then tears at it)
    shoulders: bool = True  # attach the shoulder seams
    shoulder_span: float = 0.6  # ... this fraction of the way from the neck opening to the arms
    waistband: bool = False  # attach the waist line (dress)
    pin_attachments: bool = False  # attached vertices follow their joints exactly
    arm_down_deg: float = 65.0  # the pose it is cut in: arms this far below horizontal
    relax_iterations: int = 40  # fitting passes (shrink, push out)
    solver: SolverParams = field(default_factory=SolverParams)
    roles: dict[str, str] = field(default_factory=dict)  # role -> joint name overrides

    def validate(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(
                f"garment.kind: unknown kind {self.kind!r} (known: {', '.join(KINDS)})"
            )
        if not 0.8 <= self.resolution_cm <= 6.0:
            raise ConfigError(f"garment.resolution_cm: {self.resolution_cm} is outside 0.8..6 cm")
        for name in ("ease_cm", "sleeve_ease_cm", "neck_width_cm", "density_kg_m2"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"garment.{name}: must be positive, got {getattr(self, name)}")
        for name in ("neck_drop_front_cm", "neck_drop_back_cm", "tether_slack"):
            if getattr(self, name) < 0:
                raise ConfigError(
                    f"garment.{name}: must not be negative, got {getattr(self, name)}"
                )
        if not 0 <= self.sleeve_length <= 1.5:
            raise ConfigError(f"garment.sleeve_length: {self.sleeve_length} is outside 0..1.5")
        if not 0.05 <= self.waist <= 0.9:
            raise ConfigError(f"garment.waist: {self.waist} is outside 0.05..0.9")
        if not 0 <= self.flare_deg <= 45:
            raise ConfigError(f"garment.flare_deg: {self.flare_deg} is outside 0..45 degrees")
        if not 20 <= self.arm_down_deg <= 70:
            raise ConfigError(
                f"garment.arm_down_deg: {self.arm_down_deg} is outside 20..70 degrees"
            )
        if self.relax_iterations < 0:
            raise ConfigError("garment.relax_iterations: must not be negative")
        self.solver.validate()


# The built-in garments: the defaults above are the T-shirt; the dress changes these.
PRESETS: dict[str, dict] = {
    "tshirt": {},
    "dress": {
        "kind": "dress",
        "resolution_cm": 2.0,
        "hem_cm": 16.0,
        "flare_deg": 10.0,
        "neck_drop_front_cm": 9.0,
        "neck_drop_back_cm": 4.0,
        "density_kg_m2": 0.12,
        # Measured over the robustness clips: the dress keeps its strain bound with a tighter
        # second collision pass and fewer limit sweeps than the T-shirt (a hand under its hem).
        "solver": {"recollide_tolerance": 0.009, "strain_limit_passes": 6},
    },
}


def preset(name: str) -> GarmentConfig:
    return from_dict(GarmentConfig, PRESETS[name], f"garment {name}")


def load_garment(spec: str | Path) -> GarmentConfig:
    """A built-in garment by name, or a TOML file on top of the preset of its `kind`."""
    if str(spec) in PRESETS:
        return preset(str(spec))
    path = Path(spec)
    if not path.exists():
        raise ConfigError(f"{spec}: no such garment file (built-in garments: {', '.join(PRESETS)})")
    data = read_toml(path)
    data = data.get("garment", data)
    kind = data.get("kind", "tshirt")
    if kind not in PRESETS:
        raise ConfigError(f"{path}.kind: unknown kind {kind!r} (known: {', '.join(KINDS)})")
    return from_dict(GarmentConfig, data, str(path), preset(kind))


@dataclass
class Garment:
    config: GarmentConfig
    mesh: GarmentMesh  # metres
    capsules: Capsules  # the collision body, metres
    unit_m: float  # metres per world unit of the skeleton
    local_rot: np.ndarray  # (J, 3, 3) joint rotations of the pose it was cut in (the lead-in start)
    world_pos: np.ndarray  # (J, 3) that pose, world units
    world_rot: np.ndarray  # (J, 3, 3)


def needed_roles(kind: str) -> tuple[str, ...]:
    return NEEDED_ROLES[kind]


def check_skeleton(config: GarmentConfig, skeleton) -> dict[str, int]:
    """Roles found in the skeleton; a ConfigError names the joints the garment needs and lacks."""
    roles = find_roles(skeleton, config.roles)
    require_roles(roles, NEEDED_ROLES[config.kind], f"the {config.kind}")
    return roles


MIN_CAPSULE_RADIUS_CM = 0.8  # smaller capsules (fingers, toes) are no collision body


def colliding(body) -> np.ndarray:
    """(K,) bool: which of the body's capsules the garments collide with."""
    c = body.capsules
    return np.maximum(c.radius_a, c.radius_b) * body.unit_cm >= MIN_CAPSULE_RADIUS_CM


def collision_parts(body) -> np.ndarray:
    """Body part name of each collision capsule, in the order of collision_capsules."""
    from mirrorfit.body import PARTS

    return np.array([PARTS[i] for i in np.asarray(body.capsules.part)[colliding(body)]])


def collision_capsules(body) -> Capsules:
    """The body's capsules in metres, without the finger- and toe-sized ones."""
    c = body.capsules
    keep = colliding(body)
    s = body.unit_cm / 100.0
    return Capsules(
        np.asarray(c.joint)[keep].astype(np.int32),
        np.asarray(c.local_a)[keep] * s,
        np.asarray(c.local_b)[keep] * s,
        np.asarray(c.radius_a)[keep] * s,
        np.asarray(c.radius_b)[keep] * s,
    )


# --------------------------------------------------------------------- geometry helpers


def _segment_distance(points, a, b, ra, rb):
    """(N, K) distance to tapered capsules and the axis parameter, in any dimension."""
    axis = b - a
    length2 = np.maximum(np.einsum("kc,kc->k", axis, axis), 1e-12)
    t = np.clip(np.einsum("nkc,kc->nk", points[:, None, :] - a[None], axis) / length2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * axis[None]
    dist = np.linalg.norm(points[:, None, :] - nearest, axis=-1) - (ra + t * (rb - ra))[...]
    return dist, t, nearest


def _push_out(points, a, b, ra, rb, gap, passes=3):
    """Move points out of every capsule to at least `gap` from its surface.

    `gap` is a scalar, or (N, K) per point and capsule.
    """
    p = points.copy()
    for _ in range(passes):
        dist, _, nearest = _segment_distance(p, a, b, ra, rb)
        depth_all = np.broadcast_to(gap, dist.shape) - dist
        k = np.argmax(depth_all, axis=1)
        rows = np.arange(len(p))
        depth = depth_all[rows, k]
        inside = depth > 0
        if not inside.any():
            break
        rel = p[inside] - nearest[rows[inside], k[inside]]
        n = rel / np.maximum(np.linalg.norm(rel, axis=1, keepdims=True), 1e-9)
        p[inside] += n * depth[inside, None]
    return p


@dataclass
class _Body:
    """What fitting needs from a BodyModel, in cm, bind pose."""

    joints: np.ndarray  # (J, 3)
    rot: np.ndarray  # (J, 3, 3)
    roles: dict[str, int]
    a: np.ndarray  # (K, 3) capsule ends
    b: np.ndarray
    ra: np.ndarray
    rb: np.ndarray
    part: np.ndarray  # (K,) part name per capsule
    size: float  # stature / 175 cm
    skin_vertices: np.ndarray  # (V, 3)
    skin_joint: np.ndarray  # (V,) dominant joint

    def select(self, parts) -> np.ndarray:
        return np.isin(self.part, parts)


def dressing_pose(body, arm_down_deg: float):
    """The bind pose with the arms lowered to `arm_down_deg`: (local rot, world pos, world rot).

    Each upper arm and everything below it turn about the body's forward axis at the shoulder.
    """
    from mirrorfit.skeleton.kinematics import local_rotations

    skeleton = body.skeleton
    pos = body.bind_world_pos.copy()
    rot = body.bind_world_rot.copy()
    local = local_rotations(skeleton, body.bind_values[None])[0]
    extra = np.radians(arm_down_deg - body.config.arm_down_deg)
    for side, sign in (("l", -1.0), ("r", 1.0)):
        top = body.roles[f"upper_arm_{side}"]
        c, s_ = np.cos(sign * extra), np.sin(sign * extra)
        turn = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        below = [j for j in range(skeleton.n_joints) if _descends(skeleton, j, top)]
        pivot = pos[top].copy()
        pos[below] = pivot + (pos[below] - pivot) @ turn.T
        rot[below] = turn @ rot[below]
        parent = int(skeleton.parents[top])
        local[top] = rot[parent].T @ rot[top] if parent >= 0 else rot[top]
    return local, pos, rot


def _descends(skeleton, joint: int, top: int) -> bool:
    while joint >= 0:
        if joint == top:
            return True
        joint = int(skeleton.parents[joint])
    return False


def _body_view(body, pos: np.ndarray, rot: np.ndarray) -> _Body:
    from mirrorfit.body import PARTS, skin_vertices

    u = body.unit_cm
    a, b = body.capsules.world(pos[None], rot[None])
    part = np.array([PARTS[i] for i in body.capsules.part])
    keep = colliding(body)
    verts = skin_vertices(body, pos[None], rot[None])[0].astype(np.float64) * u
    influence = body.skin_joints[np.arange(len(verts)), np.argmax(body.skin_weights, axis=1)]
    dominant = body.influence_joint[influence]  # twist and bend helpers map to their joints
    return _Body(
        joints=pos * u,
        rot=rot,
        roles=body.roles,
        a=a[0][keep] * u,
        b=b[0][keep] * u,
        ra=body.capsules.radius_a[keep] * u,
        rb=body.capsules.radius_b[keep] * u,
        part=part[keep],
        size=float(verts[:, 1].max() - verts[:, 1].min()) / REFERENCE_STATURE_CM,
        skin_vertices=verts,
        skin_joint=dominant,
    )


# --------------------------------------------------------------------- the pattern


@dataclass
class _Pattern:
    x: np.ndarray  # (nx + 1,) node x
    y: np.ndarray  # (ny + 1,) node y
    mask: np.ndarray  # (2, nx, ny) cell inside, per panel (front, back)
    kind: np.ndarray  # (2, nx, ny) open kind of each outside cell
    skirt_top: float | None  # dress: y of the waist (skirt below), else None


def _outline(cfg: GarmentConfig, body: _Body) -> _Pattern:
    s = body.size
    h = cfg.resolution_cm * s
    ease = cfg.ease_cm * s
    P, R = body.joints, body.roles
    torso = body.select(TORSO_PARTS)
    arms = {side: body.select((f"upper_arm_{side}",)) for side in "lr"}
    y_hips, y_chest = P[R["hips"], 1], P[R["chest"], 1]
    y_neck = (
        P[R["neck"], 1] if "neck" in R else P[R["chest"], 1] + 0.5 * (P[R["head"], 1] - y_chest)
    )
    dress = cfg.kind == "dress"
    if dress:
        y_waist = y_hips + cfg.waist * (y_chest - y_hips)
        knee = 0.5 * (P[R["shin_l"], 1] + P[R["shin_r"], 1])
        y_hem = knee + cfg.hem_cm * s
    else:
        y_waist = None
        y_hem = y_hips - cfg.hem_cm * s

    # Sleeve ends (or armholes) and the outline's extent.
    ends = {}
    for side in "lr":
        ua, fa = P[R[f"upper_arm_{side}"]], P[R[f"forearm_{side}"]]
        ends[side] = (ua[:2], fa[:2])
    reach = (
        max(np.abs(ua2 + cfg.sleeve_length * (fa2 - ua2))[0] for ua2, fa2 in ends.values())
        + 12.0 * s
    )
    skirt_half = 0.0
    if dress:
        skirt_half = _skirt_profile(cfg, body, y_waist, np.array([y_hem]))[0][0] + 2 * h
    x_half = max(reach, skirt_half)
    x = np.arange(-x_half, x_half + h, h)
    x = x - 0.5 * (x[0] + x[-1]) + P[R["hips"], 0]
    y0 = y_hem - 2 * h
    y = np.arange(y0, y_neck + 6.0 * s + 2 * h, h)
    cx, cy = np.meshgrid(0.5 * (x[1:] + x[:-1]), 0.5 * (y[1:] + y[:-1]), indexing="ij")
    centres = np.stack([cx.ravel(), cy.ravel()], 1)

    def distance(sel):
        d, _, _ = _segment_distance(
            centres, body.a[sel, :2], body.b[sel, :2], body.ra[sel], body.rb[sel]
        )
        return d.min(axis=1)

    d_torso = distance(torso)
    inside = d_torso <= ease
    cuff = np.zeros(len(centres), bool)
    wedge = np.zeros(len(centres), bool)
    for side in "lr":
        ua, fa = ends[side]
        axis = fa - ua
        along = (centres - ua) @ axis / max(axis @ axis, 1e-9)
        d_arm = distance(arms[side])
        in_arm = d_arm <= ease + cfg.sleeve_ease_cm * s
        # Cells nearer this arm than the torso: where sleeves (or armholes) are cut.
        arm_zone = (d_arm < d_torso) & (d_arm <= ease + 6.0 * s)
        beyond = along > max(cfg.sleeve_length, -0.05 if cfg.sleeve_length == 0 else 0.0)
        inside |= in_arm & ~beyond
        cuff |= arm_zone & beyond
        # The web the widened outlines would span under the arm, outside both body parts:
        # left out, so the underarm seam meets the side seam at the armpit itself.
        down = np.array([axis[1], -axis[0]]) * (1.0 if side == "l" else -1.0)
        below = (centres - ua) @ down > 0
        wedge |= below & (d_arm > 0) & (d_torso > 0) & (along > 0)
    inside = inside.reshape(cx.shape)
    cuff = cuff.reshape(cx.shape)
    # Round the notch between arm and torso a little and drop specks.
    radius = max(1, int(round(ARMPIT_CLOSE_CM * s / h)))
    disk = np.hypot(*np.mgrid[-radius : radius + 1, -radius : radius + 1]) <= radius
    inside = ndimage.binary_closing(np.pad(inside, radius + 1), disk)[
        radius + 1 : -radius - 1, radius + 1 : -radius - 1
    ]
    if CUT_ARMPIT_WEDGE:
        inside &= ~wedge.reshape(cx.shape)

    hem = cy < y_hem
    if dress:
        half_a, _ = _skirt_profile(cfg, body, y_waist, cy[0])
        skirt = (cy < y_waist) & (np.abs(cx - P[R["hips"], 0]) <= half_a[None, :])
        inside = np.where(cy < y_waist, skirt, inside)
    masks, kinds = [], []
    for drop in (cfg.neck_drop_front_cm * s, cfg.neck_drop_back_cm * s):
        w = cfg.neck_width_cm * s
        rel = np.clip(np.abs(cx - P[R["chest"], 0]) / w, 0.0, 1.0)
        neck = (np.abs(cx - P[R["chest"], 0]) < w) & (cy > y_neck - drop * np.sqrt(1 - rel**2))
        kind = np.full(cx.shape, SEAM, np.int8)
        kind[cuff] = CUFF
        kind[hem] = HEM
        kind[neck] = NECK
        m = inside & (kind == SEAM)
        m = ndimage.binary_opening(m, np.ones((2, 2), bool))  # no strips one cell wide
        labels, n = ndimage.label(m)
        if n > 1:
            m = labels == (np.argmax(np.bincount(labels.ravel())[1:]) + 1)
        masks.append(m)
        kinds.append(kind)
    return _Pattern(x, y, np.stack(masks), np.stack(kinds), y_waist)


def _skirt_profile(cfg, body: _Body, y_waist: float, ys: np.ndarray):
    """Half width and half depth (cm) of the skirt's cone at heights `ys` (below the waist)."""
    s = body.size
    ease = cfg.ease_cm * s
    lower = body.select(("torso", "thigh_l", "thigh_r"))
    # Body half extents sampled from the waist down to the crotch, plus the ease.
    hip_x = body.joints[body.roles["hips"], 0]
    hip_z = body.joints[body.roles["hips"], 2]
    probe_y = np.linspace(y_waist, body.joints[body.roles["hips"], 1] - 15.0 * s, 12)
    half_w = np.zeros(len(probe_y))
    half_d = np.zeros(len(probe_y))
    for i, yy in enumerate(probe_y):
        grid = np.linspace(-40 * s, 40 * s, 161)
        pts_x = np.stack([hip_x + grid, np.full_like(grid, yy), np.full_like(grid, hip_z)], 1)
        d, _, _ = _segment_distance(
            pts_x, body.a[lower], body.b[lower], body.ra[lower], body.rb[lower]
        )
        hit = d.min(1) <= ease
        half_w[i] = np.abs(grid[hit]).max() if hit.any() else 0.0
        pts_z = np.stack([np.full_like(grid, hip_x), np.full_like(grid, yy), hip_z + grid], 1)
        d, _, _ = _segment_distance(
            pts_z, body.a[lower], body.b[lower], body.ra[lower], body.rb[lower]
        )
        hit = d.min(1) <= ease
        half_d[i] = np.abs(grid[hit]).max() if hit.any() else 0.0
    # Each probe's clearance (plus 1 cm) flares out below it at the skirt's angle; the skirt
    # follows the widest of those cones, so a wide hip widens the skirt only by the flare below
    # it, not by the steep line from the waist that clears it.
    slope = np.tan(np.radians(cfg.flare_deg))
    slope_d = slope * half_d[0] / max(half_w[0], 1e-6)
    need_w = np.maximum(half_w + 1.0 * s, half_w[0])
    need_d = np.maximum(half_d + 1.0 * s, half_d[0])
    need_w[0], need_d[0] = half_w[0], half_d[0]
    ys = np.minimum(np.asarray(ys, float), y_waist)  # at the waist line or below
    below = np.maximum(probe_y[None, :] - ys[:, None], 0.0)  # (n, probes) drop under each probe
    reached = ys[:, None] <= probe_y[None, :] + 1e-9
    # Between probes, the clearance interpolated at ys itself (probe_y descends).
    here_w = np.interp(-ys, -probe_y, need_w, right=0.0)
    here_d = np.interp(-ys, -probe_y, need_d, right=0.0)
    cone_w = np.where(reached, need_w[None] + slope * below, 0.0).max(axis=1)
    cone_d = np.where(reached, need_d[None] + slope_d * below, 0.0).max(axis=1)
    return np.maximum(cone_w, here_w), np.maximum(cone_d, here_d)


# --------------------------------------------------------------------- the mesh


@dataclass
class _Sewn:
    rest: np.ndarray  # (V, 3) rough positions, cm
    faces: np.ndarray
    face_uvs: np.ndarray
    node_of: np.ndarray  # (V, 3): panel, i, j of each vertex (front id for seams)
    collar: np.ndarray  # vertex ids
    seam_vertices: np.ndarray  # front and back share these
    skirt: np.ndarray  # (V,) bool
    limit_paths: list  # straight grid-line paths per stride, for the long-range stretch limits


def _sew(pattern: _Pattern) -> _Sewn:
    mask, kind = pattern.mask, pattern.kind
    _, nx, ny = mask.shape
    pad_m = np.pad(mask, ((0, 0), (1, 1), (1, 1)))
    pad_k = np.pad(kind, ((0, 0), (1, 1), (1, 1)))
    # The four cells around node (i, j) are cells (i-1..i, j-1..j) -> padded (i..i+1, j..j+1).
    around_m = np.stack(
        [pad_m[:, di : di + nx + 1, dj : dj + ny + 1] for di in (0, 1) for dj in (0, 1)]
    )
    around_k = np.stack(
        [pad_k[:, di : di + nx + 1, dj : dj + ny + 1] for di in (0, 1) for dj in (0, 1)]
    )
    used = around_m.any(axis=0)  # (2, nx+1, ny+1)
    boundary = used & ~around_m.all(axis=0)
    # A seam node touches an outside cell that is no opening; where a seam meets an opening
    # (hem corners, cuff corners, the ends of the shoulder seams) it is still sewn.
    outside_seam = (~around_m & (around_k == SEAM)).any(axis=0)
    neck_side = (~around_m & (around_k == NECK)).any(axis=0)
    seam = boundary & outside_seam
    weld = seam[0] & seam[1]

    def cells_of(panel):
        return np.argwhere(mask[panel])

    # A cell whose four corners are all welded would be its own back: drop it.
    for panel in (0, 1):
        for i, j in cells_of(panel):
            if weld[i, j] and weld[i + 1, j] and weld[i + 1, j + 1] and weld[i, j + 1]:
                raise ConfigError(
                    "garment outline too thin for its resolution: lower resolution_cm"
                )

    ids = -np.ones((2, nx + 1, ny + 1), np.int64)
    front = np.argwhere(used[0])
    ids[0][used[0]] = np.arange(len(front))
    back_own = used[1] & ~weld
    n_front = len(front)
    ids[1][back_own] = n_front + np.arange(back_own.sum())
    ids[1][weld] = ids[0][weld]
    n = n_front + int(back_own.sum())
    node_of = np.zeros((n, 3), np.int64)
    node_of[ids[0][used[0]]] = np.c_[np.zeros(n_front, np.int64), front]
    back_nodes = np.argwhere(back_own)
    node_of[ids[1][back_own]] = np.c_[np.ones(len(back_nodes), np.int64), back_nodes]

    x, y = pattern.x, pattern.y
    width = x[-1] - x[0]
    scale = max(2 * width, y[-1] - y[0])
    faces, face_uvs = [], []
    for panel in (0, 1):
        cells = cells_of(panel)
        i, j = cells[:, 0], cells[:, 1]
        c00, c10 = ids[panel, i, j], ids[panel, i + 1, j]
        c11, c01 = ids[panel, i + 1, j + 1], ids[panel, i, j + 1]
        w00, w10, w11, w01 = weld[i, j], weld[i + 1, j], weld[i + 1, j + 1], weld[i, j + 1]
        # Alternate diagonals; at an outline corner through the corner (no loose ear
        # triangles); never one joining two seam nodes (it would be shared).
        main = (i + j) % 2 == 0
        pm = pad_m[panel]
        left, right = ~pm[i, j + 1], ~pm[i + 2, j + 1]
        below, above = ~pm[i + 1, j], ~pm[i + 1, j + 2]
        main = np.where((left & below) | (right & above), True, main)
        main = np.where((left & above) | (right & below), False, main)
        main = np.where(w00 & w11, False, np.where(w10 & w01, True, main))
        tri = np.where(
            main[:, None, None],
            np.stack([np.stack([c00, c10, c11], 1), np.stack([c00, c11, c01], 1)], 1),
            np.stack([np.stack([c00, c10, c01], 1), np.stack([c10, c11, c01], 1)], 1),
        ).reshape(-1, 3)
        corners = np.stack(
            [
                np.stack([i, j], 1),
                np.stack([i + 1, j], 1),
                np.stack([i + 1, j + 1], 1),
                np.stack([i, j + 1], 1),
            ],
            1,
        )
        pick = np.where(
            main[:, None, None],
            np.array([[0, 1, 2], [0, 2, 3]])[None],
            np.array([[0, 1, 3], [1, 2, 3]])[None],
        )
        corner_ij = np.take_along_axis(corners[:, None, :, :], pick[..., None], axis=2).reshape(
            -1, 3, 2
        )
        px, py = x[corner_ij[..., 0]], y[corner_ij[..., 1]]
        if panel == 0:
            uv = np.stack([(px - x[0]) / scale, (py - y[0]) / scale], -1)
        else:
            tri = tri[:, ::-1]
            uv = np.stack([(width + x[-1] - px) / scale, (py - y[0]) / scale], -1)[:, ::-1]
        faces.append(tri)
        face_uvs.append(uv)
    faces, face_uvs = _fill_small_holes(
        np.concatenate(faces).astype(np.int32), np.concatenate(face_uvs)
    )
    collar = np.unique(np.concatenate([ids[p][neck_side[p] & used[p]] for p in (0, 1)]))
    limit_paths = _grid_paths(mask, ids, LIMIT_STRIDES) + _border_paths(faces, BORDER_STRIDES)
    skirt = np.zeros(n, bool)
    if pattern.skirt_top is not None:
        skirt = y[node_of[:, 2]] < pattern.skirt_top - 1e-9
    return _Sewn(
        rest=np.zeros((n, 3)),
        faces=faces,
        face_uvs=face_uvs,
        node_of=node_of,
        collar=collar,
        seam_vertices=np.flatnonzero(weld[node_of[:, 1], node_of[:, 2]] & (node_of[:, 0] == 0)),
        skirt=skirt,
        limit_paths=limit_paths,
    )


def _fill_small_holes(faces: np.ndarray, face_uvs: np.ndarray, max_vertices: int = 8):
    """Close border loops of at most `max_vertices` with a fan of triangles.

    Where the front and back outlines differ by a cell at a seam, sewing can leave a pinhole;
    the fitting's border smoothing would shrink it to a point (edges of zero length). Real
    openings (neck, cuffs, armholes, hem) are far longer.
    """
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(directed, axis=1)
    _, inverse, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    border = directed[count[inverse.ravel()] == 1]
    following: dict[int, int] = {}
    for a, b in border.tolist():
        following[b] = -1 if b in following else a  # -1: the border touches itself here
    corner_uv = {}
    for f, c in zip(faces.ravel().tolist(), face_uvs.reshape(-1, 2), strict=True):
        corner_uv.setdefault(f, c)
    new_faces, seen = [], set()
    for start in sorted(following):
        if start in seen:
            continue
        loop, v = [start], following[start]
        while v not in (start, -1) and len(loop) <= max_vertices:
            loop.append(v)
            v = following.get(v, -1)
        seen.update(loop)
        if v == start and 3 <= len(loop) <= max_vertices:
            new_faces += [(loop[0], loop[k], loop[k + 1]) for k in range(1, len(loop) - 1)]
    if not new_faces:
        return faces, face_uvs
    added = np.array(new_faces, np.int32)
    added_uvs = np.array([[corner_uv[v] for v in tri] for tri in new_faces], face_uvs.dtype)
    return np.concatenate([faces, added]), np.concatenate([face_uvs, added_uvs])


def _border_paths(faces: np.ndarray, strides) -> list[np.ndarray]:
    """Vertex paths of k edges along the open borders (hem, cuffs, neckline): a hem tape."""
    uniq, count = edge_face_counts(faces)
    border = uniq[count == 1]
    nxt: dict[int, list[int]] = {}
    for a, b in border.tolist():
        nxt.setdefault(a, []).append(b)
        nxt.setdefault(b, []).append(a)
    out = []
    seen: set[int] = set()
    for start in sorted(nxt):
        if start in seen or len(nxt[start]) != 2:
            continue
        loop, prev, cur = [start], -1, start
        while True:
            seen.add(cur)
            options = [v for v in nxt[cur] if v != prev]
            if not options or len(nxt[cur]) != 2:
                break
            prev, cur = cur, options[0]
            if cur == start:
                break
            loop.append(cur)
        ring = np.array(loop + loop, np.int64)  # closed loops wrap around
        n = len(loop)
        for k in strides:
            if n > 2 * k:
                out.append(np.stack([ring[i : i + k + 1] for i in range(n)]))
    return out


def _grid_paths(mask: np.ndarray, ids: np.ndarray, strides) -> list[np.ndarray]:
    """Vertex paths of `k` edges along straight grid lines inside each panel, per stride k."""
    out = []
    for panel in (0, 1):
        m = np.pad(mask[panel], 1)
        # Grid edge (i, j)-(i+1, j) exists if a cell beside it is inside; so does (i, j)-(i, j+1).
        along_x = m[1:-1, :-1] | m[1:-1, 1:]  # (nx, ny + 1)
        along_y = m[:-1, 1:-1] | m[1:, 1:-1]  # (nx + 1, ny)
        for k in strides:
            for edges, axis in ((along_x, 0), (along_y, 1)):
                n = edges.shape[axis]
                if n < k:
                    continue
                run = np.cumsum(np.insert(edges, 0, 0, axis=axis), axis=axis)
                full = np.take(run, range(k, n + 1), axis=axis) - np.take(
                    run, range(0, n - k + 1), axis=axis
                )
                starts = np.argwhere(full == k)
                steps = np.arange(k + 1)
                if axis == 0:
                    path = ids[panel][starts[:, 0, None] + steps, starts[:, 1, None]]
                else:
                    path = ids[panel][starts[:, 0, None], starts[:, 1, None] + steps]
                out.append(path)
    return out


def _lift(cfg: GarmentConfig, body: _Body, pattern: _Pattern, sewn: _Sewn) -> np.ndarray:
    """Rough 3D positions: front nodes on the front of the offset body, back nodes behind."""
    s = body.size
    ease = cfg.ease_cm * s
    panel, i, j = sewn.node_of.T
    px, py = pattern.x[i], pattern.y[j]
    sel = body.select(TORSO_PARTS + ("upper_arm_l", "upper_arm_r"))
    zs = np.arange(-40.0, 40.0, 1.0) * s + body.joints[body.roles["hips"], 2]
    pts = np.stack(np.broadcast_arrays(px[:, None], py[:, None], zs[None]), -1).reshape(-1, 3)
    d, _, nearest = _segment_distance(pts, body.a[sel], body.b[sel], body.ra[sel], body.rb[sel])
    hit = (d.min(1) <= ease).reshape(len(px), len(zs))
    z_front = np.where(hit.any(1), zs[np.where(hit, np.arange(len(zs)), -1).max(1)], np.nan)
    z_back = np.where(
        hit.any(1), zs[np.where(hit, np.arange(len(zs)), len(zs)).min(1) % len(zs)], np.nan
    )
    centre_z = body.joints[body.roles["chest"], 2]
    z = np.where(panel == 0, z_front, z_back)
    welded = np.zeros(len(px), bool)
    welded[sewn.seam_vertices] = True  # every welded node is a front node on a seam
    z = np.where(welded & np.isfinite(z_front), 0.5 * (z_front + z_back), z)
    z = np.where(np.isfinite(z), z, centre_z)
    if sewn.skirt.any():
        k = sewn.skirt
        half_a, half_b = _skirt_profile(cfg, body, pattern.skirt_top, py[k])
        cx = body.joints[body.roles["hips"], 0]
        cz = body.joints[body.roles["hips"], 2]
        bulge = half_b * np.sqrt(np.clip(1 - ((px[k] - cx) / half_a) ** 2, 0, 1))
        side = np.where(panel[k] == 0, 1.0, -1.0)
        z[k] = cz + np.where(welded[k], 0.0, side * bulge)
    return np.stack([px, py, z], 1)


def _adjacency(faces: np.ndarray, n: int):
    """Row-normalised neighbour means over all edges, and over open-boundary edges only."""
    uniq, count = edge_face_counts(faces)
    border = uniq[count == 1]

    def mean(pairs):
        i = np.r_[pairs[:, 0], pairs[:, 1]]
        j = np.r_[pairs[:, 1], pairs[:, 0]]
        a = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
        a.data[:] = 1.0
        deg = np.asarray(a.sum(1)).ravel()
        return sp.diags(1.0 / np.maximum(deg, 1)) @ a, deg

    all_mean, _ = mean(uniq)
    border_mean, border_deg = mean(border)
    return all_mean, border_mean, border_deg > 0


def _vertex_normals(p: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = p[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n = np.zeros_like(p)
    for c in range(3):
        np.add.at(n, faces[:, c], face_n)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _sleeve_gap(cfg, body: _Body, p: np.ndarray) -> np.ndarray:
    """(N, K) fitting gap: `ease_cm`, widened towards the cuffs by `sleeve_ease_cm`.

    Only sleeve vertices (nearer an upper arm than the torso) keep off their arm's capsules by
    more: the ease grows from nothing at the shoulder joint to the whole extra at the cuff, so
    a loose cuff can take a forearm bent against it without stretching.
    """
    s = body.size
    gap = np.full((len(p), len(body.a)), cfg.ease_cm * s)
    if cfg.sleeve_length <= 0:
        return gap
    dist, _, _ = _segment_distance(p, body.a, body.b, body.ra, body.rb)
    torso = dist[:, body.select(TORSO_PARTS)].min(axis=1)
    for side in "lr":
        arm = body.select((f"upper_arm_{side}",))
        ua = body.joints[body.roles[f"upper_arm_{side}"]]
        fa = body.joints[body.roles[f"forearm_{side}"]]
        axis = fa - ua
        along = (p - ua) @ axis / max(axis @ axis, 1e-9)
        ramp = np.clip(along / cfg.sleeve_length, 0.0, 1.0)
        sleeve = dist[:, arm].min(axis=1) < torso
        extra = np.where(sleeve, cfg.sleeve_ease_cm * s * ramp, 0.0)
        gap[:, arm] += extra[:, None]
    return gap


def _relax(cfg, body: _Body, pattern: _Pattern, sewn: _Sewn, p: np.ndarray) -> np.ndarray:
    gap = _sleeve_gap(cfg, body, p)
    all_mean, border_mean, on_border = _adjacency(sewn.faces, len(p))
    skirt = sewn.skirt
    cx = body.joints[body.roles["hips"], 0]
    cz = body.joints[body.roles["hips"], 2]
    for _ in range(cfg.relax_iterations):
        smooth = np.where(on_border[:, None], border_mean @ p, all_mean @ p)
        step = smooth - p
        # Slide freely along the surface (even triangles), shrink gently across it (hug the
        # body, bridge its hollows).
        n = _vertex_normals(p, sewn.faces)
        across = np.einsum("vc,vc->v", step, n)[:, None] * n
        p = p + TANGENT_RELAX * (step - across) + SHRINK_RELAX * across
        if skirt.any():
            half_a, half_b = _skirt_profile(cfg, body, pattern.skirt_top, p[skirt, 1])
            ang = np.arctan2((p[skirt, 2] - cz) / half_b, (p[skirt, 0] - cx) / half_a)
            p[skirt, 0] = cx + half_a * np.cos(ang)
            p[skirt, 2] = cz + half_b * np.sin(ang)
        p = _push_out(p, body.a, body.b, body.ra, body.rb, gap)
    return p


def _collapse_short_edges(p: np.ndarray, sewn: _Sewn, min_cm: float, rounds: int = 4):
    """Weld the ends of edges shorter than `min_cm` (the fitting squeezes the armpit creases).

    An edge of a fifth of the resolution turns a sub-millimetre nudge from a collision into a
    large strain. Each collapse keeps the mesh a manifold (the two ends share exactly the
    neighbours of the faces on the edge) and a border vertex stays put.
    """
    for _ in range(rounds):
        faces = sewn.faces
        n = len(p)
        edges, count = edge_face_counts(faces)
        length = np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1)
        short = np.flatnonzero(length < min_cm)
        if not len(short):
            break
        on_border = np.zeros(n, bool)
        on_border[edges[count == 1].ravel()] = True
        neighbours: list[set[int]] = [set() for _ in range(n)]
        for a, b in edges.tolist():
            neighbours[a].add(b)
            neighbours[b].add(a)
        merged_into = np.arange(n)
        touched = np.zeros(n, bool)
        p = p.copy()
        for k in short[np.argsort(length[short])]:
            a, b = edges[k]
            if touched[a] or touched[b]:
                continue  # its neighbourhood changed this round; next round
            border_edge = count[k] == 1
            if on_border[a] and on_border[b] and not border_edge:
                continue  # would pinch the border
            if len(neighbours[a] & neighbours[b]) != (1 if border_edge else 2):
                continue
            if on_border[b] and not on_border[a]:
                a, b = b, a
            p[a] = p[a] if on_border[a] and not border_edge else 0.5 * (p[a] + p[b])
            merged_into[b] = a
            touched[list(neighbours[a] | neighbours[b] | {a, b})] = True
        if not touched.any():
            break
        faces = merged_into[faces]
        whole = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
        whole &= faces[:, 0] != faces[:, 2]
        kept = np.flatnonzero(merged_into == np.arange(n))
        new_id = -np.ones(n, np.int64)
        new_id[kept] = np.arange(len(kept))
        renumber = new_id[merged_into]
        sewn = _Sewn(
            rest=sewn.rest[kept],
            faces=renumber[faces[whole]].astype(np.int32),
            face_uvs=sewn.face_uvs[whole],
            node_of=sewn.node_of[kept],
            collar=np.unique(renumber[sewn.collar]),
            seam_vertices=np.unique(renumber[sewn.seam_vertices]),
            skirt=sewn.skirt[kept],
            limit_paths=[renumber[path] for path in sewn.limit_paths],
        )
        p = p[kept]
    return p, sewn


def _bind_to_joints(body: _Body, points_cm: np.ndarray, vertices: np.ndarray, allowed: list[int]):
    """Joint per vertex (the dominant one of the nearest skin vertex, among `allowed`)."""
    tree = cKDTree(body.skin_vertices)
    _, nearest = tree.query(points_cm[vertices])
    joint = body.skin_joint[nearest]
    fallback = allowed[0]
    return np.where(np.isin(joint, allowed), joint, fallback)


# Body parts whose capsules may press into those of another limb (soft contact), by limb.
CONTACT_LIMBS = {
    "trunk": ("torso",),
    "arm_l": ("upper_arm_l", "forearm_l", "hand_l"),
    "arm_r": ("upper_arm_r", "forearm_r", "hand_r"),
    "leg_l": ("thigh_l", "shin_l"),
    "leg_r": ("thigh_r", "shin_r"),
}
# The trunk and a leg meet at the hip joint: their capsules overlap there by design.
_JOINED = {frozenset(("trunk", "leg_l")), frozenset(("trunk", "leg_r"))}


def contact_pairs(body) -> np.ndarray:
    """(P, 2) collision capsules of two limbs that may press together (soft contact).

    Only capsules apart in the bind pose: those that overlap there (the upper arm's top in the
    shoulder) are one body, not two parts in contact.
    """
    parts = collision_parts(body)
    limb_of = {part: limb for limb, members in CONTACT_LIMBS.items() for part in members}
    limb = np.array([limb_of.get(str(p), "") for p in parts])
    caps = collision_capsules(body)
    a, b = caps.world(body.bind_world_pos * body.unit_cm / 100.0, body.bind_world_rot)
    i, j = np.triu_indices(caps.n, 1)
    ok = (limb[i] != "") & (limb[j] != "") & (limb[i] != limb[j])
    ok &= np.array(
        [frozenset((x, y)) not in _JOINED for x, y in zip(limb[i], limb[j], strict=True)]
    )
    i, j = i[ok], j[ok]
    (ga_i, gb_i), _ = contact_give(
        a[i],
        b[i],
        a[j],
        b[j],
        caps.radius_a[i],
        caps.radius_b[i],
        caps.radius_a[j],
        caps.radius_b[j],
    )
    apart = (ga_i == 0) & (gb_i == 0)
    return np.stack([i[apart], j[apart]], axis=1).astype(np.int32)


def build_garment(config: GarmentConfig, body) -> Garment:
    """Cut, sew and fit the garment to `body` (a mirrorfit.body.BodyModel) in its dressing pose."""
    config.validate()
    local_rot, pose_pos, pose_rot = dressing_pose(body, config.arm_down_deg)
    view = _body_view(body, pose_pos, pose_rot)
    require_roles(view.roles, NEEDED_ROLES[config.kind], f"the {config.kind}")
    pattern = _outline(config, view)
    sewn = _sew(pattern)
    rough = _lift(config, view, pattern, sewn)
    rest_cm = _relax(config, view, pattern, sewn, rough)
    R = view.roles
    s = view.size
    rest_cm, sewn = _collapse_short_edges(rest_cm, sewn, MIN_EDGE * config.resolution_cm * s)

    attach = []
    if config.collar:
        collar = sewn.collar
        if not config.collar_front:
            forward = rest_cm[collar, 2] - view.joints[R["chest"], 2]
            collar = collar[forward <= 0.5 * forward.max()]
        attach.append((collar, [R["chest"]] + [R[r] for r in ("neck",) if r in R]))
    if config.shoulders:
        seam = sewn.seam_vertices
        px = rest_cm[seam, 0] - view.joints[R["chest"], 0]
        arm_x = min(abs(view.joints[R["upper_arm_l"], 0]), abs(view.joints[R["upper_arm_r"], 0]))
        top = rest_cm[seam, 1] > view.joints[R["upper_arm_l"], 1] - 3.0 * s
        # From the neck opening's edge, this fraction of the way out to the arm joints (on a
        # narrow-shouldered skeleton the opening alone spans most of the way).
        neck_x = config.neck_width_cm * s
        reach = neck_x + config.shoulder_span * max(arm_x - neck_x, 0.0)
        chosen = seam[top & (np.abs(px) <= reach + 1e-6)]
        shoulder_joints = [R["chest"]] + [R[r] for r in ("shoulder_l", "shoulder_r") if r in R]
        attach.append((chosen, shoulder_joints))
    if config.waistband and pattern.skirt_top is not None:
        # The grid row just above the skirt, front and back.
        node_y = pattern.y[sewn.node_of[:, 2]]
        waist_y = node_y[~sewn.skirt].min()
        trunk = [R[r] for r in ("hips", "spine", "chest") if r in R]
        attach.append((np.flatnonzero(np.isclose(node_y, waist_y)), trunk))
    vertices, joints = [], []
    for verts, allowed in attach:
        verts = np.setdiff1d(verts, np.concatenate(vertices) if vertices else [])
        vertices.append(verts)
        joints.append(_bind_to_joints(view, rest_cm, verts, allowed))
    attach_vertex = np.concatenate(vertices).astype(np.int64) if vertices else np.zeros(0, np.int64)
    attach_joint = np.concatenate(joints).astype(np.int64) if joints else np.zeros(0, np.int64)

    rest_m = rest_cm / 100.0
    joint_m = view.joints / 100.0
    offsets = np.einsum(
        "aji,aj->ai", view.rot[attach_joint], rest_m[attach_vertex] - joint_m[attach_joint]
    )
    mesh = build_garment_mesh(
        rest_m,
        sewn.faces,
        sewn.face_uvs,
        attach_vertex,
        attach_joint,
        offsets,
        density=config.density_kg_m2,
        tether_slack=config.tether_slack,
        pin_attachments=config.pin_attachments,
        limit_paths=sewn.limit_paths,
    )
    capsules = collision_capsules(body)
    capsules.contact_pairs = contact_pairs(body)
    capsules.contact_yield = config.solver.contact_yield
    return Garment(config, mesh, capsules, body.unit_cm / 100.0, local_rot, pose_pos, pose_rot)
