"""The procedural body: build it on a skeleton, skin it over a motion."""

from dataclasses import dataclass

import numpy as np

from mirrorfit.body.bind import body_scale, canonical_bind, default_reference, guess_unit_cm
from mirrorfit.body.capsules import CapsuleSet, part_capsules
from mirrorfit.body.charts import SUIT_CHARTS, suit_uv
from mirrorfit.body.config import BodyConfig
from mirrorfit.body.layout import PARTS, SKIN_PARTS, Layout, build_layout
from mirrorfit.body.surface import extract, part_fields, sample_grid, taubin, vertex_normals
from mirrorfit.body.twist import TwistRig, build_rig, rig_matrices
from mirrorfit.body.weights import skin_weights
from mirrorfit.errors import ConfigError
from mirrorfit.skeleton.model import Skeleton
from mirrorfit.skeleton.roles import find_roles


@dataclass(repr=False)
class BodyModel:
    skeleton: Skeleton
    roles: dict[str, int]
    unit_cm: float  # centimetres per world unit
    bind_values: np.ndarray  # (n_channels,) the bind pose as channel values
    bind_world_pos: np.ndarray  # (J, 3)
    bind_world_rot: np.ndarray  # (J, 3, 3)
    vertices: np.ndarray  # (V, 3) float32, bind pose, world units
    normals: np.ndarray  # (V, 3) float32, outward unit normals
    faces: np.ndarray  # (T, 3) int32, counter-clockwise seen from outside
    skin_joints: np.ndarray  # (V, 4) int32 influence indices (joints, then twist influences)
    skin_weights: np.ndarray  # (V, 4) float32, rows sum to 1
    vertex_part: np.ndarray  # (V,) int16 index into PARTS
    is_skin: np.ndarray  # (V,) bool: head, hands, feet
    face_chart: np.ndarray  # (T,) int32 suit chart per face (-1 for skin faces)
    corner_uv_cm: np.ndarray  # (T, 3, 2) float32 suit coordinates (cm) of each face's corners
    n_charts: int
    capsules: CapsuleSet
    config: BodyConfig
    chart_names: tuple[str, ...] = SUIT_CHARTS  # name of each chart index
    twist_rig: TwistRig | None = None  # virtual twist / bend-helper influences after the joints
    # (n_influences,) the skeleton joint each influence mostly follows (identity for the joints).
    influence_joint: np.ndarray | None = None

    def __post_init__(self):
        if self.influence_joint is None:
            extra = self.twist_rig.joint if self.twist_rig is not None else []
            self.influence_joint = np.concatenate(
                [np.arange(self.skeleton.n_joints), extra]
            ).astype(np.int32)

    @property
    def n_influences(self) -> int:
        """Skinning influences: the J joints, then the twist rig's."""
        return len(self.influence_joint)


def build_body(
    skeleton: Skeleton,
    config: BodyConfig | None = None,
    reference_values: np.ndarray | None = None,
    unit_cm: float | None = None,
) -> BodyModel:
    """A closed, skinned mannequin fitted to the skeleton's bone lengths.

    reference_values: a frame of the motion (n_channels,) whose bone twists the bind pose keeps
    (default: zero rotations, position channels at the offsets).
    """
    config = config or BodyConfig()
    config.validate()
    unit_cm = guess_unit_cm(skeleton) if unit_cm is None else float(unit_cm)
    if not unit_cm > 0:
        raise ConfigError(f"unit_cm must be positive, got {unit_cm}")
    roles = find_roles(skeleton, config.roles)
    if reference_values is None:
        reference = default_reference(skeleton)
    else:
        reference = np.asarray(reference_values, dtype=np.float64).reshape(-1)
        if reference.shape != (skeleton.n_channels,):
            raise ConfigError(
                f"reference_values has {reference.size} values, the skeleton {skeleton.n_channels}"
            )
    bind = canonical_bind(skeleton, roles, reference, config, unit_cm)
    size = body_scale(skeleton, roles, config, unit_cm)
    layout = build_layout(skeleton, roles, bind.world_pos * unit_cm, size, unit_cm, config)
    voxel = config.voxel_cm * size
    field, origin = sample_grid(layout, voxel)
    verts, faces = extract(field, origin, voxel)
    verts = taubin(verts, faces, config.smooth_iterations)
    normals = vertex_normals(verts, faces)
    fields = part_fields(layout, verts)
    groups = layout.combine(fields, verts[:, 0], verts[:, 1])
    vertex_part = np.argmin(np.stack([fields[p] for p in PARTS], axis=1), axis=1)
    rig = build_rig(skeleton, roles, bind.world_pos, bind.world_rot)
    joints, weights = skin_weights(
        skeleton, roles, layout, verts, groups, faces, config.weight_smooth_cm, rig
    )
    face_chart, corner_uv = suit_uv(layout, verts, faces, vertex_part)
    capsules = fit_capsules(layout, roles, bind.world_pos, bind.world_rot, unit_cm)
    return BodyModel(
        skeleton=skeleton,
        roles=roles,
        unit_cm=unit_cm,
        bind_values=bind.values,
        bind_world_pos=bind.world_pos,
        bind_world_rot=bind.world_rot,
        vertices=(verts / unit_cm).astype(np.float32),
        normals=normals.astype(np.float32),
        faces=faces.astype(np.int32),
        skin_joints=joints,
        skin_weights=weights,
        vertex_part=vertex_part.astype(np.int16),
        is_skin=np.isin(vertex_part, [PARTS.index(p) for p in SKIN_PARTS]),
        face_chart=face_chart,
        corner_uv_cm=corner_uv,
        n_charts=len(SUIT_CHARTS),
        capsules=capsules,
        config=config,
        twist_rig=rig,
    )


def _part_joint(part: str, roles: dict[str, int]) -> int:
    if part == "neck":
        return roles.get("neck", roles["head"])
    if part.startswith("shoulder"):
        return roles.get(part, roles["chest"])
    return roles[part]


def fit_capsules(
    layout: Layout, roles: dict[str, int], pos: np.ndarray, rot: np.ndarray, unit_cm: float
) -> CapsuleSet:
    """Capsules inside every part, each on the bone that carries it."""
    margin = 0.4 * layout.scale
    trunk = sorted(
        (layout.joints_cm[j, 1], j)
        for j in set(roles[r] for r in ("hips", "spine", "chest") if r in roles)
    )
    rows = []
    for part, prim in layout.prims.items():
        for a, b, ra, rb in part_capsules(prim, margin):
            mid = 0.5 * (a + b)
            if part == "torso":
                joint = [j for y, j in trunk if y <= mid[1]] or [trunk[0][1]]
                joint = joint[-1]
            elif part.startswith("foot") and f"toes_{part[-1]}" in roles:
                toes = roles[f"toes_{part[-1]}"]
                joint = toes if mid[2] > layout.joints_cm[toes, 2] else roles[part]
            else:
                joint = _part_joint(part, roles)
            rows.append((joint, a, b, ra, rb, PARTS.index(part)))
    joint = np.array([r[0] for r in rows])
    world_a = np.array([r[1] for r in rows]) / unit_cm
    world_b = np.array([r[2] for r in rows]) / unit_cm
    inv = np.transpose(rot[joint], (0, 2, 1))
    return CapsuleSet(
        joint=joint.astype(np.int32),
        local_a=np.einsum("kab,kb->ka", inv, world_a - pos[joint]),
        local_b=np.einsum("kab,kb->ka", inv, world_b - pos[joint]),
        radius_a=np.array([max(r[3], 0.05) for r in rows]) / unit_cm,
        radius_b=np.array([max(r[4], 0.05) for r in rows]) / unit_cm,
        part=np.array([r[5] for r in rows], dtype=np.int16),
    )


def skinning_matrices(body: BodyModel, world_pos: np.ndarray, world_rot: np.ndarray) -> np.ndarray:
    """(F, n_influences, 4, 4) float32 world-from-bind transforms of the skinning influences.

    The first J are the joints' (world transform times inverse bind transform); then the twist
    rig's (body.influence_joint names the joint each follows). skin_joints index these.
    """
    world_pos = np.asarray(world_pos, dtype=np.float64).reshape(-1, body.skeleton.n_joints, 3)
    world_rot = np.asarray(world_rot, dtype=np.float64).reshape(-1, body.skeleton.n_joints, 3, 3)
    rel = world_rot @ np.transpose(body.bind_world_rot, (0, 2, 1))[None]
    out = np.zeros((*world_pos.shape[:2], 4, 4))
    out[..., :3, :3] = rel
    out[..., :3, 3] = world_pos - np.einsum("fjab,jb->fja", rel, body.bind_world_pos)
    out[..., 3, 3] = 1.0
    if body.twist_rig is not None and len(body.twist_rig):
        extra = rig_matrices(
            body.twist_rig, world_pos, world_rot, body.bind_world_pos, body.bind_world_rot
        )
        out = np.concatenate([out, extra], axis=1)
    return out.astype(np.float32)


def skin_vertices(
    body: BodyModel, world_pos: np.ndarray, world_rot: np.ndarray, chunk: int = 16
) -> np.ndarray:
    """(F, V, 3) float32 skinned vertex positions (world units) for joint transforms per frame."""
    mats = skinning_matrices(body, world_pos, world_rot)
    verts = body.vertices.astype(np.float32)
    out = np.empty((len(mats), len(verts), 3), dtype=np.float32)
    for f0 in range(0, len(mats), chunk):
        m = mats[f0 : f0 + chunk, :, :3, :]  # (f, J, 3, 4)
        acc = np.zeros((len(m), len(verts), 3), dtype=np.float32)
        for k in range(body.skin_joints.shape[1]):
            mk = m[:, body.skin_joints[:, k]]  # (f, V, 3, 4)
            moved = np.einsum("fvab,vb->fva", mk[..., :3], verts) + mk[..., 3]
            acc += body.skin_weights[None, :, k, None] * moved
        out[f0 : f0 + chunk] = acc
    return out


def skin_normals(body: BodyModel, skinned: np.ndarray) -> np.ndarray:
    """(F, V, 3) float32 unit normals of skinned positions (F, V, 3)."""
    return vertex_normals(np.asarray(skinned, dtype=np.float64), body.faces).astype(np.float32)
