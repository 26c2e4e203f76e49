"""Linear-blend skinning weights from the bind-pose layout.

Along each chain of bones (trunk, arms, legs, neck-head) the weight passes from bone to bone
across a plane through each joint (normal: the bisector of the two bones) over a smooth ramp a
fraction of the shorter bone wide; each limb takes over from the trunk where its part of the
field gets closer than the trunk's, so the fillets at shoulders, hips and neck blend smoothly
while the armpits and crotch stay sharp.
"""

import numpy as np

from mirrorfit.body.bind import path_between
from mirrorfit.body.layout import LIMBS, Layout
from mirrorfit.body.twist import TwistRig, split_weights
from mirrorfit.skeleton.model import Skeleton

MAX_INFLUENCES = 4


def smoothstep(x: np.ndarray, lo, hi) -> np.ndarray:
    t = np.clip((x - lo) / np.maximum(hi - lo, 1e-9), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def chains(skeleton: Skeleton, roles: dict[str, int], layout: Layout) -> dict[str, tuple]:
    """Per chain: joint indices and the point the last bone points at (cm)."""
    hips, chest, head = roles["hips"], roles["chest"], roles["head"]
    neck_cm = layout.joints_cm[roles.get("neck", head)]
    out = {"trunk": (path_between(skeleton, hips, chest), neck_cm)}
    out["neckhead"] = (path_between(skeleton, chest, head)[1:], layout.head_top)
    for s in "lr":
        arm = path_between(skeleton, chest, roles[f"hand_{s}"])[1:]
        out[f"arm_{s}"] = (arm, layout.hand_tip[s])
        end = roles.get(f"toes_{s}", roles[f"foot_{s}"])
        out[f"leg_{s}"] = (path_between(skeleton, hips, end)[1:], layout.toe_tip[s])
    return out


def chain_weights(joints: list[int], tip: np.ndarray, pos: np.ndarray, points: np.ndarray, blend):
    """(N, len) weights along one chain; joints at the same place as their child are skipped."""
    pts = [pos[j] for j in joints] + [tip]
    keep = [i for i in range(len(joints)) if np.linalg.norm(pts[i + 1] - pts[i]) > 1e-6]
    if not keep:
        keep = [len(joints) - 1]
    idx = [joints[i] for i in keep]
    nodes = [pts[i] for i in keep] + [tip]
    sig = [np.ones(len(points))]
    for k in range(1, len(idx)):
        d_in, d_out = nodes[k] - nodes[k - 1], nodes[k + 1] - nodes[k]
        l_in, l_out = np.linalg.norm(d_in), np.linalg.norm(d_out)
        normal = d_in / l_in + d_out / l_out
        normal /= np.linalg.norm(normal)
        half = blend * min(l_in, l_out)
        sig.append(smoothstep((points - nodes[k]) @ normal, -half, half))
    sig.append(np.zeros(len(points)))
    w = np.empty((len(points), len(idx)))
    acc = np.ones(len(points))
    for i in range(len(idx)):
        acc = acc * sig[i]
        w[:, i] = acc * (1.0 - sig[i + 1])
    return idx, w


def skin_weights(
    skeleton: Skeleton,
    roles: dict[str, int],
    layout: Layout,
    points: np.ndarray,
    groups: dict[str, np.ndarray],
    faces: np.ndarray | None = None,
    smooth_cm: float = 3.0,
    rig: TwistRig | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(V, 4) influence indices and weights (rows sum to 1) for bind-pose points (cm).

    Influences are the joints, then the rig's twist and helper influences (if a rig is given).
    """
    n_joints = skeleton.n_joints
    blend = layout.config.weight_blend
    full = np.zeros((len(points), n_joints))
    chain_map = chains(skeleton, roles, layout)
    trunk_idx, trunk_w = chain_weights(*chain_map["trunk"], layout.joints_cm, points, blend)
    # Limbs hardly blend with each other: a point goes to its nearest limb (a soft minimum over
    # ~1.5 cm, so the neck and shoulders meet smoothly), which shares it with the trunk across
    # the fillet between them.
    names = list(LIMBS)
    dist = np.stack([groups[limb] for limb in names], axis=1)
    near = np.exp(-(dist - dist.min(axis=1, keepdims=True)) / (1.5 * layout.scale))
    near /= near.sum(axis=1, keepdims=True)
    trunk_share = np.ones(len(points))
    for i, limb in enumerate(names):
        k = layout.limb_blend(limb, points[:, 0], points[:, 1])
        reach = np.maximum(k, 1.0 * layout.scale)
        share = smoothstep(groups["trunk"] - groups[limb], -0.25 * reach, reach) * near[:, i]
        idx, w = chain_weights(*chain_map[limb], layout.joints_cm, points, blend)
        full[:, idx] += w * share[:, None]
        trunk_share -= share
    full[:, trunk_idx] += trunk_w * trunk_share[:, None]
    if faces is not None:
        full = diffuse_weights(points, faces, full, smooth_cm * layout.scale)
    if rig is not None and len(rig):
        # After the smoothing: the split is smooth already, and diffusing every influence would
        # spread small weights of very different transforms that the top-4 cut then drops.
        full = np.concatenate([full, np.zeros((len(points), len(rig)))], axis=1)
        full = split_weights(rig, full, points, layout.joints_cm)
    order = np.argsort(-full, axis=1)
    top = order[:, :MAX_INFLUENCES]
    weights = np.take_along_axis(full, top, axis=1)
    if full.shape[1] > MAX_INFLUENCES:
        # Keep the cut continuous: the strongest dropped weight comes off every kept one, so an
        # influence fades to 0 where it trades places with the next (no seam between vertices).
        weights -= np.take_along_axis(full, order[:, MAX_INFLUENCES : MAX_INFLUENCES + 1], axis=1)
    weights[weights < 1e-3] = 0.0
    weights /= weights.sum(axis=1, keepdims=True)
    return top.astype(np.int32), weights.astype(np.float32)


def cotangent_system(verts: np.ndarray, faces: np.ndarray):
    """Stiffness (V, V) of the cotangent Laplacian and lumped vertex areas (V,)."""
    import scipy.sparse as sp

    n = len(verts)
    rows, cols, vals = [], [], []
    a = verts[faces]  # (T, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]), axis=1)
    for k in range(3):
        i, j, o = faces[:, (k + 1) % 3], faces[:, (k + 2) % 3], faces[:, k]
        u, v = verts[i] - verts[o], verts[j] - verts[o]
        cot = np.einsum("ij,ij->i", u, v) / np.maximum(
            np.linalg.norm(np.cross(u, v), axis=1), 1e-12
        )
        # Clamp: obtuse angles give negative weights that make the solve overshoot.
        w = 0.5 * np.clip(cot, 0.0, 10.0)
        rows += [i, j]
        cols += [j, i]
        vals += [w, w]
    off = sp.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    ).tocsr()
    stiff = sp.diags(np.asarray(off.sum(axis=1)).ravel()) - off
    mass = np.zeros(n)
    np.add.at(mass, faces.ravel(), np.repeat(area / 3.0, 3))
    return stiff.tocsc(), mass


def diffuse_weights(
    verts: np.ndarray, faces: np.ndarray, weights: np.ndarray, reach: np.ndarray
) -> np.ndarray:
    """Screened Poisson smoothing of per-joint weights over the surface (as in bone heat).

    Solves (K + M H) w = M H w0 with H = 1 / reach^2, so sharp seams (armpit, crotch) relax
    over a surface distance about `reach` (cm) while smooth weights stay as they are.
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    stiff, mass = cotangent_system(verts, faces)
    screen = mass / np.maximum(reach, 1e-3) ** 2
    solver = splu((stiff + sp.diags(screen)).tocsc())
    used = np.flatnonzero(weights.max(axis=0) > 0)
    out = np.zeros_like(weights)
    out[:, used] = solver.solve(screen[:, None] * weights[:, used])
    return np.clip(out, 0.0, None)
