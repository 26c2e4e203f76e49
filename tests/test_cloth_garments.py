"""Garments cut and fitted to the procedural body, and their config files."""

from pathlib import Path

import numpy as np
import pytest

from mirrorfit.body import build_body
from mirrorfit.cloth.capsules import body_distance, capsule_distance
from mirrorfit.cloth.garments import (
    GarmentConfig,
    build_garment,
    check_skeleton,
    collision_parts,
    load_garment,
    preset,
)
from mirrorfit.cloth.mesh import edge_face_counts
from mirrorfit.config import load_config
from mirrorfit.errors import ConfigError
from mirrorfit.skeleton.builtin import builtin_skeleton
from mirrorfit.skeleton.model import Skeleton

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def body():
    return build_body(builtin_skeleton())


@pytest.fixture(scope="module")
def tshirt(body):
    return build_garment(preset("tshirt"), body)


@pytest.fixture(scope="module")
def dress(body):
    return build_garment(preset("dress"), body)


def test_config_files_hold_the_built_in_garments():
    assert load_config(GarmentConfig, ROOT / "configs/garments/tshirt.toml") == GarmentConfig()
    assert load_config(GarmentConfig, ROOT / "configs/garments/dress.toml") == preset("dress")
    assert load_garment(ROOT / "configs/garments/dress.toml") == preset("dress")


def test_a_garment_file_starts_from_the_preset_of_its_kind(tmp_path):
    path = tmp_path / "long_dress.toml"
    path.write_text('kind = "dress"\nhem_cm = -10.0\n')
    got = load_garment(path)
    assert got.hem_cm == -10.0 and got.neck_drop_front_cm == preset("dress").neck_drop_front_cm
    assert got.neck_drop_front_cm != GarmentConfig().neck_drop_front_cm


@pytest.mark.parametrize(
    "text, field",
    [
        ("ease_cm = -1.0\n", "ease_cm"),
        ('ease_cm = "loose"\n', "ease_cm"),
        ("sleeve_lenght = 0.3\n", "sleeve_lenght"),
        ("[solver]\nfriction = -0.2\n", "friction"),
        ("[solver]\nstrain_limit_relaxation = 2.5\n", "strain_limit_relaxation"),
        ("[solver]\ncontact_yield = 1.0\n", "contact_yield"),
        ("[solver]\nstrain_limit_contact_weight = 0.0\n", "strain_limit_contact_weight"),
        ("[solver]\nstrain_guard = 0.03\n", "strain_guard"),
        ("[solver]\ncompression_limit = 1.5\n", "compression_limit"),
        ("[solver]\nbody_grid = 0.5\n", "body_grid"),
        ("[solver]\nbody_margin = -0.001\n", "body_margin"),
        ('kind = "toga"\n', "kind"),
    ],
)
def test_a_bad_garment_field_is_named(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=field):
        load_garment(path)


def test_a_skeleton_without_arms_is_refused_by_name():
    full = builtin_skeleton()
    keep = [j for j, n in enumerate(full.names) if "Arm" not in n and "Hand" not in n]
    remap = {j: k for k, j in enumerate(keep)}
    armless = Skeleton(
        [full.names[j] for j in keep],
        [remap.get(int(full.parents[j]), -1) for j in keep],
        full.offsets[keep],
        [full.channels[j] for j in keep],
    )
    with pytest.raises(ConfigError, match="upper_arm_l.*upper_arm_r"):
        check_skeleton(preset("tshirt"), armless)


def test_tshirt_resolution_and_topology(tshirt):
    mesh = tshirt.mesh
    assert mesh.n_vertices >= 2000
    assert mesh.render.n_vertices >= 5000
    counts = edge_face_counts(mesh.faces)[1]
    assert counts.max() == 2  # manifold
    # Openings: neckline, hem and two cuffs are the only borders; everything else is sewn.
    assert (counts == 1).sum() < 0.05 * len(counts)
    uv = mesh.render.uvs
    assert uv.min() >= 0.0 and uv.max() <= 1.0


@pytest.mark.parametrize("name", ["tshirt", "dress"])
def test_no_proxy_edge_is_far_shorter_than_the_resolution(name, tshirt, dress):
    # A sliver edge turns a sub-millimetre collision nudge into a tear-sized strain.
    garment = {"tshirt": tshirt, "dress": dress}[name]
    mesh = garment.mesh
    edges, count = edge_face_counts(mesh.faces)
    length = np.linalg.norm(mesh.rest[edges[:, 0]] - mesh.rest[edges[:, 1]], axis=1)
    resolution_m = garment.config.resolution_cm / 100.0
    assert np.percentile(length, 1) >= 0.6 * resolution_m
    assert length.min() >= 0.4 * resolution_m
    assert count.max() == 2  # still a manifold


def test_tshirt_fits_over_the_body_at_rest(tshirt):
    mesh, caps = tshirt.mesh, tshirt.capsules
    a, b = caps.world(tshirt.world_pos[None] * tshirt.unit_m, tshirt.world_rot[None])
    gap = body_distance(mesh.rest, a[0], b[0], caps.radius_a, caps.radius_b)
    assert gap.min() > 0.01  # outside every capsule, by more than a centimetre
    assert np.median(gap) < 0.06  # and close to the body: a fitted shell
    # Collar and shoulders hold it; every free vertex has a tether that is slack at rest.
    assert len(mesh.attach_vertex) >= 20
    d = np.linalg.norm(mesh.rest[mesh.tether_vertex] - mesh.rest[mesh.tether_anchor], axis=1)
    assert np.all(d <= mesh.tether_length)
    assert len(mesh.tether_vertex) == mesh.n_vertices - len(mesh.attach_vertex)


def test_tshirt_covers_torso_and_upper_arms_only(tshirt, body):
    rest_cm = tshirt.mesh.rest * 100 / body.unit_cm
    pos = tshirt.world_pos
    roles = body.roles
    assert rest_cm[:, 1].min() < pos[roles["hips"], 1]  # past the hips
    assert rest_cm[:, 1].max() < pos[roles["head"], 1]  # below the head
    # Short sleeves: the cloth nearest each upper arm ends well before the elbow.
    caps = tshirt.capsules
    a, b = caps.world(tshirt.world_pos[None] * tshirt.unit_m, tshirt.world_rot[None])
    gap = capsule_distance(tshirt.mesh.rest, a[0], b[0], caps.radius_a, caps.radius_b)
    nearest = collision_parts(body)[gap.argmin(axis=1)]
    for side in "lr":
        shoulder, elbow = pos[roles[f"upper_arm_{side}"]], pos[roles[f"forearm_{side}"]]
        axis = elbow - shoulder
        along = (rest_cm[nearest == f"upper_arm_{side}"] - shoulder) @ axis / (axis @ axis)
        assert len(along) > 100 and along.max() < 0.6


def test_dress_skirt_flares_from_the_waist_to_above_the_knees(dress, body):
    rest_cm = dress.mesh.rest * 100 / body.unit_cm
    pos = dress.world_pos
    roles = body.roles
    knee = pos[roles["shin_l"], 1]
    hem = rest_cm[:, 1].min()
    assert knee < hem < knee + 25
    hips_y = pos[roles["hips"], 1]
    centre = pos[roles["hips"], [0, 2]]

    def girth(y):
        ring = rest_cm[np.abs(rest_cm[:, 1] - y) < 1.5][:, [0, 2]]
        return np.linalg.norm(ring - centre, axis=1).mean()

    assert girth(hem + 3) > girth(hips_y) + 3
    # It hangs from its collar and shoulders; nothing holds the skirt.
    attached_cm = rest_cm[dress.mesh.attach_vertex]
    assert len(attached_cm) > 20 and attached_cm[:, 1].min() > pos[roles["chest"], 1]


def test_a_pinhole_left_by_sewing_is_closed_and_openings_stay_open():
    from mirrorfit.cloth.garments import _fill_small_holes

    n = 5  # 4 x 4 quads, consistently oriented; the middle-ish quad (1, 1) is missing
    quads = [(i, j) for i in range(4) for j in range(4) if (i, j) != (1, 1)]
    faces = []
    for i, j in quads:
        a, b, c, d = i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1
        faces += [(a, b, c), (a, c, d)]
    faces = np.array(faces, np.int32)
    uvs = np.random.default_rng(0).random((len(faces), 3, 2))
    filled, filled_uvs = _fill_small_holes(faces, uvs)
    assert len(filled) == len(faces) + 2 and len(filled_uvs) == len(filled)
    counts = edge_face_counts(filled)[1]
    assert (counts == 1).sum() == 16  # only the outer border (16 edges) is left open
    directed = np.concatenate([filled[:, [0, 1]], filled[:, [1, 2]], filled[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)  # the patch keeps the orientation


def test_limbs_pressed_together_yield_but_joints_do_not(tshirt, body):
    caps = tshirt.capsules
    parts = collision_parts(body)
    pairs = {tuple(sorted((str(parts[i]), str(parts[j])))) for i, j in caps.contact_pairs}
    assert ("forearm_r", "torso") in pairs and ("thigh_l", "thigh_r") in pairs
    assert ("forearm_l", "forearm_r") in pairs and ("forearm_l", "thigh_l") in pairs
    # Parts that meet at a joint overlap by design: no contact between them.
    assert not any("shoulder" in p or "neck" in p or "foot" in p for pair in pairs for p in pair)
    assert ("thigh_l", "torso") not in pairs
    assert caps.contact_yield == preset("tshirt").solver.contact_yield > 0
    # Every pair is apart in the bind pose, so the garment's rest fit sees rigid capsules.
    a, b = caps.world(body.bind_world_pos * body.unit_cm / 100, body.bind_world_rot)
    ra, rb = caps.radii(a, b)
    assert np.array_equal(ra, caps.radius_a) and np.array_equal(rb, caps.radius_b)
