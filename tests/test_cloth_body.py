"""The garment collides with the body mesh that is drawn: the baked field, then a short drape."""

import numpy as np
import pytest

from mirrorfit.body import build_body
from mirrorfit.cloth.backend import init_taichi
from mirrorfit.cloth.body_field import bake_body_field
from mirrorfit.cloth.garments import load_garment
from mirrorfit.cloth.mesh_distance import signed_distance
from mirrorfit.cloth.metrics import drape_stats, skinned_body
from mirrorfit.skeleton.procedural import generate


@pytest.fixture(scope="module")
def walk():
    motion = generate("walk", 24, 0)
    body = build_body(motion.skeleton, reference_values=motion.values[0])
    return motion, body


@pytest.fixture(scope="module")
def field(walk):
    _, body = walk
    return bake_body_field(body, body.unit_cm / 100.0)


def test_field_agrees_with_the_bind_mesh(walk, field):
    _, body = walk
    unit_m = body.unit_cm / 100.0
    verts = body.vertices.astype(np.float64) * unit_m
    rng = np.random.default_rng(0)
    pick = rng.integers(0, len(verts), 2000)
    points = verts[pick] + body.normals[pick] * rng.uniform(-0.02, 0.02, (2000, 1))
    exact = signed_distance(points, verts, body.faces)
    err = np.abs(field.sample(points) - exact)
    assert np.median(err) < 0.0005 and np.percentile(err, 99) < 0.003
    # Its sign: inside where the mesh says inside.
    assert (np.sign(field.sample(points)) == np.sign(exact))[np.abs(exact) > 0.003].all()


def test_influence_matrices_skin_the_bind_mesh(walk, field):
    motion, body = walk
    from mirrorfit.body import skin_vertices
    from mirrorfit.skeleton.kinematics import forward_kinematics

    unit_m = body.unit_cm / 100.0
    pos, rot = forward_kinematics(motion.skeleton, motion.values[[5]])
    mats = field.influence_matrices(pos * unit_m, rot)[0]  # (I, 3, 4)
    verts = body.vertices.astype(np.float64) * unit_m
    moved = np.einsum("vkab,vb->vka", mats[body.skin_joints, :, :3], verts)
    moved += mats[body.skin_joints, :, 3]
    blended = np.einsum("vk,vka->va", body.skin_weights, moved)
    want = skin_vertices(body, pos, rot)[0] * unit_m
    assert np.abs(blended - want).max() < 1e-5


def test_tshirt_stays_out_of_the_drawn_body_and_within_strain(walk):
    from mirrorfit.cloth.drape import drape

    init_taichi("cpu")
    motion, body = walk
    garment = load_garment("tshirt")
    d = drape(
        motion.slice(0, 12), garment, substeps=50, lead_in_frames=30, settle_frames=15, body=body
    )
    g = d.garment
    render = g.mesh.render
    positions = render.positions(d.proxy_positions.astype(float))
    rest = render.positions(g.mesh.rest)
    shown = skinned_body(body, d.frame_world_pos, d.frame_world_rot, g.unit_m)
    stats = drape_stats(positions, render.faces, rest, shown, body.faces)
    assert stats.finite
    assert stats.worst_penetrating_fraction <= 0.005, stats
    assert stats.max_strain <= 0.25 and stats.frames_strain_ok >= 0.95, stats
    assert stats.max_distance_m < 0.30
