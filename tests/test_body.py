"""The procedural body: a closed mannequin on any skeleton, skinned without collapse."""

from dataclasses import replace

import numpy as np
import pytest
from mesh_oracles import solid_angle_winding

from mirrorfit.body import (
    PARTS,
    BodyConfig,
    build_body,
    guess_unit_cm,
    skin_normals,
    skin_vertices,
    skinning_matrices,
)
from mirrorfit.body.capsules import capsule_distance
from mirrorfit.body.quality import edges, skinning_quality
from mirrorfit.config import load_config
from mirrorfit.errors import ConfigError
from mirrorfit.io.bvh import read_bvh
from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.kinematics import forward_kinematics, local_rotations, set_rotations
from mirrorfit.skeleton.model import Skeleton
from mirrorfit.skeleton.procedural import generate

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def builtin_body():
    return build_body(builtin_skeleton())


@pytest.fixture(scope="module")
def bandai_motion(mocap_dir):
    return read_bvh(mocap_dir / "dataset-1_kick_normal_001.bvh")


@pytest.fixture(scope="module")
def bandai_body(bandai_motion):
    return build_body(bandai_motion.skeleton, reference_values=bandai_motion.values[0])


@pytest.fixture(params=["builtin", "bandai"])
def body(request):
    return request.getfixturevalue(f"{request.param}_body")


def _components(faces: np.ndarray, n: int) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = edges(faces)
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[0]


def test_mesh_is_one_closed_outward_surface(body):
    v, f = body.vertices, body.faces
    assert len(v) >= 5000 and v.dtype == np.float32 and f.dtype == np.int32
    assert _components(f, len(v)) == 1
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert (counts == 2).all(), "every edge is shared by exactly two faces"
    a, b, c = (v[f[:, i]].astype(np.float64) for i in range(3))
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6
    assert volume > 0, "counter-clockwise seen from outside"
    # Normals point away from the bone the vertex rides on.
    joint = body.skin_joints[np.arange(len(v)), body.skin_weights.argmax(axis=1)]
    centre = body.bind_world_pos[body.influence_joint[joint]]
    assert np.allclose(np.linalg.norm(body.normals, axis=1), 1, atol=1e-4)
    outward = np.einsum("ij,ij->i", body.normals, v - centre) > 0
    assert outward.mean() > 0.9


def test_weights_and_parts(body):
    w, j = body.skin_weights, body.skin_joints
    assert w.shape == j.shape == (len(body.vertices), 4)
    assert np.allclose(w.sum(axis=1), 1, atol=1e-5) and (w >= 0).all()
    assert j.min() >= 0 and j.max() < body.n_influences
    n_joints = body.skeleton.n_joints
    follows = body.influence_joint
    assert follows.shape == (body.n_influences,) and body.n_influences > n_joints
    assert (follows[:n_joints] == np.arange(n_joints)).all()
    # Twist influences ride on the arms and shins, where the weights use them.
    limbs = [body.roles[f"{r}_{s}"] for r in ("upper_arm", "forearm", "shin") for s in "lr"]
    assert set(follows[n_joints:]) == set(limbs)
    strongest = np.zeros(body.n_influences)
    np.maximum.at(strongest, j.ravel(), w.ravel())
    assert (strongest[n_joints:] > 0.15).all(), strongest
    top, bottom = np.argmax(body.vertices[:, 1]), np.argmin(body.vertices[:, 1])
    assert PARTS[body.vertex_part[top]] == "head" and body.is_skin[top]
    assert PARTS[body.vertex_part[bottom]].startswith("foot") and body.is_skin[bottom]
    for part in PARTS:
        assert (body.vertex_part == PARTS.index(part)).sum() > 50, part
    for side, sign in (("l", 1), ("r", -1)):
        tip = np.argmax(sign * body.vertices[:, 0])
        assert PARTS[body.vertex_part[tip]] == f"hand_{side}" and body.is_skin[tip]
    torso = body.vertex_part == PARTS.index("torso")
    assert not body.is_skin[torso].any()
    # Hands are skinned to the hand joints, the head to the head.
    hand = body.vertex_part == PARTS.index("hand_l")
    assert (j[hand, 0][w[hand, 0] > 0.9] == body.roles["hand_l"]).mean() > 0.5


def test_bind_pose_is_canonical(body):
    pos, r = body.bind_world_pos, body.roles
    unit = body.unit_cm
    assert pos[r["head"], 1] > pos[r["chest"], 1] > pos[r["hips"], 1] > pos[r["shin_l"], 1]
    assert pos[r["hand_l"], 0] > pos[r["chest"], 0] + 30 / unit  # subject's left is +X
    assert pos[r["hand_r"], 0] < pos[r["chest"], 0] - 30 / unit
    toes = body.vertices[body.vertex_part == PARTS.index("foot_l")]
    assert toes[:, 2].max() > pos[r["foot_l"], 2] + 8 / unit  # feet point forward (+Z)
    assert abs(body.vertices[:, 1].min()) < 1.0 / unit  # standing on y = 0
    wp, wr = forward_kinematics(body.skeleton, body.bind_values[None])
    assert np.allclose(wp[0], pos, atol=1e-6)


def test_skinning_at_bind_pose_is_identity(body):
    wp, wr = forward_kinematics(body.skeleton, body.bind_values[None])
    mats = skinning_matrices(body, wp, wr)
    assert mats.shape == (1, body.n_influences, 4, 4) and mats.dtype == np.float32
    assert np.allclose(mats[0], np.eye(4), atol=1e-5)
    skinned = skin_vertices(body, wp, wr)
    assert skinned.shape == (1, len(body.vertices), 3)
    assert np.allclose(skinned[0], body.vertices, atol=1e-4)
    normals = skin_normals(body, skinned)
    assert np.einsum("ij,ij->i", normals[0], body.normals).min() > 0.99


def test_rigid_motion_moves_body_rigidly(builtin_body):
    body = builtin_body
    values = np.repeat(body.bind_values[None], 2, axis=0)
    values[1, :3] += [10.0, 0.0, -5.0]  # Hips position channels
    values[1, 3] += 30.0  # Hips Z rotation
    wp, wr = forward_kinematics(body.skeleton, values)
    skinned = skin_vertices(body, wp, wr)
    expected = (body.vertices - wp[0, 0]) @ (wr[1, 0] @ wr[0, 0].T).T + wp[1, 0]
    assert np.allclose(skinned[1], expected, atol=1e-3)


def test_config_file_matches_defaults_and_rejects_bad_fields(tmp_path):
    assert load_config(BodyConfig, ROOT / "configs" / "body.toml") == BodyConfig()
    bad = tmp_path / "bad.toml"
    bad.write_text("[thigh]\nat = [0.0, 1.0]\nwidth = [-3.0, 4.0]\ndepth = [4.0, 4.0]\n")
    with pytest.raises(ConfigError, match="thigh"):
        load_config(BodyConfig, bad)
    bad.write_text("voxel_cm = 0\n")
    with pytest.raises(ConfigError, match="voxel_cm"):
        load_config(BodyConfig, bad)
    bad.write_text("no_such_field = 1\n")
    with pytest.raises(ConfigError, match="no_such_field"):
        load_config(BodyConfig, bad)
    with pytest.raises(ConfigError, match="roles"):
        build_body(builtin_skeleton(), BodyConfig(roles={"thigh_l": "NoSuchJoint"}))


def test_walk_keeps_elbows_and_knees_and_edges(bandai_body, mocap_dir):
    walk = read_bvh(mocap_dir / "dataset-1_walk_normal_001.bvh")
    wp, wr = forward_kinematics(walk.skeleton, walk.values[::2])
    q = skinning_quality(bandai_body, wp, wr)
    assert q["finite"]
    assert q["max_edge_stretch"] < 3.0
    for role in ("forearm_l", "forearm_r", "shin_l", "shin_r", "hand_l", "hand_r"):
        assert q[f"section_{role}"] > 0.5, (role, q)


@pytest.mark.parametrize("motion", ["kick", "babble"])
def test_extreme_motion_has_no_explosion_or_extra_collapse(motion, request):
    if motion == "kick":
        body = request.getfixturevalue("bandai_body")
        values = request.getfixturevalue("bandai_motion").values[::2]
    else:
        body = request.getfixturevalue("builtin_body")
        values = generate("babble", 240, seed=1).values[::2]
    wp, wr = forward_kinematics(body.skeleton, values)
    q = skinning_quality(body, wp, wr)
    assert q["finite"]
    assert q["p999_edge_stretch"] < 3.0 and q["max_edge_stretch"] < 4.5, q
    # Sections shrink no more than blending two bones must (cos of half the bend, squared
    # cosine of half the twist): no weight artefacts on top of linear blend skinning.
    for key, value in q.items():
        if key.startswith("section_vs_lbs"):
            assert value > 0.8, (key, q)


def _twisted(body, role: str, degrees: np.ndarray):
    """World transforms (F frames) of the bind pose with both hands turned about the forearm
    (role "hand") or both upper arms about their own bone (role "upper_arm") by `degrees`."""
    from scipy.spatial.transform import Rotation

    sk = body.skeleton
    values = np.repeat(body.bind_values[None], len(degrees), axis=0)
    local = local_rotations(sk, values)
    for side in "lr":
        if role == "hand":  # the hand's offset is the forearm bone, in the forearm's frame
            joint = body.roles[f"hand_{side}"]
            axis = sk.offsets[joint]
        else:  # the forearm's offset is the upper arm bone, in the upper arm's frame
            joint = body.roles[f"upper_arm_{side}"]
            axis = sk.offsets[body.roles[f"forearm_{side}"]]
        axis = axis / np.linalg.norm(axis)
        turn = Rotation.from_rotvec(np.radians(degrees)[:, None] * axis).as_matrix()
        local[:, joint] = turn @ local[:, joint] if role == "hand" else local[:, joint] @ turn
    return forward_kinematics(sk, set_rotations(sk, values, local))


def test_twist_bones_keep_a_twisted_wrist(builtin_body):
    body = builtin_body
    wp, wr = _twisted(body, "hand", np.linspace(0.0, 165.0, 11))
    q = skinning_quality(body, wp, wr)
    # Plain linear blend skinning of the same weights on the skeleton's joints only.
    plain = replace(body, skin_joints=body.influence_joint[body.skin_joints])
    q_plain = skinning_quality(plain, wp, wr)
    for side in "lr":
        assert q_plain[f"section_hand_{side}"] < 0.3, q_plain  # the candy wrapper
        assert q[f"section_hand_{side}"] > 0.6, q
        assert q[f"section_forearm_{side}"] > 0.9, q
    assert q["max_edge_stretch"] < 2.0, q


def test_twist_through_a_half_turn_is_continuous(builtin_body):
    """A fraction of a twist has two choices past 180 deg; the skin must not jump between them."""
    body = builtin_body
    step = 2.0
    wp, wr = _twisted(body, "upper_arm", np.arange(150.0, 212.0, step))
    skinned = skin_vertices(body, wp, wr).astype(np.float64) * body.unit_cm
    jump = np.linalg.norm(np.diff(skinned, axis=0), axis=2).max()
    # The arm turns rigidly by `step` per frame: points 8 cm off its axis move 0.3 cm.
    assert jump < 1.5, jump
    q = skinning_quality(body, wp, wr)
    assert q["finite"] and q["max_edge_stretch"] < 3.0, q


def test_capsules_sit_just_inside_the_skin(builtin_body):
    body = builtin_body
    caps = body.capsules
    wp, wr = forward_kinematics(body.skeleton, body.bind_values[None])
    a, b = caps.world(wp, wr)
    assert a.shape == b.shape == (1, len(caps), 3)
    # Points along every capsule axis are inside the mesh.
    t = np.array([0.0, 0.5, 1.0])[None, :, None]
    axis_points = (a[0][:, None] + t * (b[0] - a[0])[:, None]).reshape(-1, 3)
    assert (solid_angle_winding(axis_points, body.vertices, body.faces) > 0.5).all()
    # The limb skin lies within about 2 cm outside the capsules.
    d = capsule_distance(body.vertices, a[0], b[0], caps.radius_a, caps.radius_b).min(axis=1)
    limbs = np.isin(body.vertex_part, [i for i, p in enumerate(PARTS) if p[-2:] in ("_l", "_r")])
    gap_cm = d[limbs] * body.unit_cm
    assert np.mean(gap_cm > -0.2) > 0.99 and np.mean(gap_cm < 2.0) > 0.95
    # Capsules ride on their joints: turning the whole body keeps the skin-capsule gaps.
    values = body.bind_values[None].copy()
    values[0, 3] += 40.0  # Hips Z rotation
    wp2, wr2 = forward_kinematics(body.skeleton, values)
    a2, b2 = caps.world(wp2, wr2)
    skinned = skin_vertices(body, wp2, wr2)[0]
    d2 = capsule_distance(skinned, a2[0], b2[0], caps.radius_a, caps.radius_b).min(axis=1)
    assert np.allclose(d2, d, atol=1e-3)


def test_suit_coordinates_are_surface_centimetres(body):
    chart = body.face_chart
    assert chart.dtype == np.int32 and body.corner_uv_cm.shape == (len(body.faces), 3, 2)
    assert set(np.unique(chart)) <= set(range(-1, body.n_charts))
    skin_faces = body.is_skin[body.faces].all(axis=1)
    assert (chart[skin_faces] == -1).all() and (
        chart[~body.is_skin[body.faces].any(axis=1)] >= 0
    ).all()
    suit = np.flatnonzero(chart >= 0)
    faces = np.random.default_rng(0).choice(suit, 3000, replace=False)
    corners = body.vertices[body.faces[faces]].astype(np.float64) * body.unit_cm
    uv = body.corner_uv_cm[faces].astype(np.float64)
    length_3d = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2)
    length_uv = np.linalg.norm(uv - np.roll(uv, 1, axis=1), axis=2)
    error = np.abs(length_uv / length_3d - 1).max(axis=1)
    assert np.mean(error < 0.15) > 0.97, np.mean(error < 0.15)
    assert np.median(error) < 0.05
    # No folds: every chart keeps one orientation.
    uv = body.corner_uv_cm.astype(np.float64)
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    signed = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    for c in range(body.n_charts):
        in_chart = signed[chart == c]
        assert len(in_chart) > 100 and max(np.mean(in_chart > 0), np.mean(in_chart < 0)) > 0.995


def _cmu_skeleton() -> Skeleton:
    """The built-in skeleton under CMU names, with a LowerBack and a Neck1 joint added."""
    base = builtin_skeleton()
    rename = {"Spine": "LowerBack", "Spine1": "Spine", "Chest": "Spine1", "Head": "Head"}
    rename.update({f"{s}UpLeg": f"{s}UpLeg" for s in ("Left", "Right")})
    names = [rename.get(n, n) for n in base.names]
    names, parents = list(names), list(base.parents)
    offsets, channels = [o.copy() for o in base.offsets], list(base.channels)
    # Split the neck: Neck -> Neck1 -> Head.
    neck = names.index("Neck")
    head = names.index("Head")
    names.append("Neck1")
    parents.append(neck)
    offsets.append(offsets[head] * 0.4)
    channels.append(base.channels[head])
    offsets[head] = offsets[head] * 0.6
    parents[head] = len(names) - 1
    order = _parents_first(parents)
    index = {old: new for new, old in enumerate(order)}
    return Skeleton(
        [names[i] for i in order],
        [index[parents[i]] if parents[i] >= 0 else -1 for i in order],
        np.array([offsets[i] for i in order]),
        [channels[i] for i in order],
        {index[j]: site for j, site in base.end_sites.items()},
    )


def _parents_first(parents: list[int]) -> list[int]:
    order, seen = [], set()
    while len(order) < len(parents):
        for i, p in enumerate(parents):
            if i not in seen and (p < 0 or p in seen):
                order.append(i)
                seen.add(i)
    return order


def test_cmu_names_and_metres():
    sk = _cmu_skeleton()
    body = build_body(sk, BodyConfig(voxel_cm=1.6))
    names = {role: sk.names[j] for role, j in body.roles.items()}
    assert names["thigh_l"] == "LeftUpLeg" and names["upper_arm_r"] == "RightArm"
    assert names["forearm_l"] == "LeftForeArm" and names["hips"] == "Hips"
    assert len(body.vertices) >= 5000 and _components(body.faces, len(body.vertices)) == 1
    top = np.argmax(body.vertices[:, 1])
    assert PARTS[body.vertex_part[top]] == "head"
    # The same skeleton in metres gives the same body, a hundred times smaller.
    metres = Skeleton(
        sk.names,
        sk.parents,
        sk.offsets / 100,
        sk.channels,
        {j: s / 100 for j, s in sk.end_sites.items()},
    )
    assert guess_unit_cm(metres) == 100.0 and guess_unit_cm(sk) == 1.0
    small = build_body(metres, BodyConfig(voxel_cm=1.6))
    assert small.unit_cm == 100.0
    assert np.allclose(small.vertices * 100, body.vertices, atol=1e-3)
    assert np.allclose(small.capsules.radius_a * 100, body.capsules.radius_a, atol=1e-4)
