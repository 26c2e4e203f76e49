"""The procedural body: a closed mannequin on any skeleton, skinned without collapse."""

import numpy as np
import pytest

from mirrorfit.body import (
    PARTS,
    BodyConfig,
    build_body,
    skin_normals,
    skin_vertices,
    skinning_matrices,
)
from mirrorfit.body.quality import edges
from mirrorfit.config import load_config
from mirrorfit.errors import ConfigError
from mirrorfit.io.bvh import read_bvh
from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.kinematics import forward_kinematics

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
    centre = body.bind_world_pos[joint]
    assert np.allclose(np.linalg.norm(body.normals, axis=1), 1, atol=1e-4)
    outward = np.einsum("ij,ij->i", body.normals, v - centre) > 0
    assert outward.mean() > 0.9


def test_weights_and_parts(body):
    w, j = body.skin_weights, body.skin_joints
    assert w.shape == j.shape == (len(body.vertices), 4)
    assert np.allclose(w.sum(axis=1), 1, atol=1e-5) and (w >= 0).all()
    assert j.min() >= 0 and j.max() < body.skeleton.n_joints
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
    assert mats.shape == (1, body.skeleton.n_joints, 4, 4) and mats.dtype == np.float32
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
