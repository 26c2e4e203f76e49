"""The suit renderer: OpenCV-exact projection, exact masks, suit colours, noise and objects."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from mirrorfit.body import skin_vertices, skinning_matrices
from mirrorfit.io.camera import Camera
from mirrorfit.render import FrameLook, SuitPattern, SuitRenderer, create_context
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.procedural import generate
from mirrorfit.stages.synth import frame_look, plan_clip
from mirrorfit.synth.config import SynthConfig
from mirrorfit.synth.suit import suit_palette

GREY = (0.5, 0.5, 0.5)
GREY8 = 128


@pytest.fixture(scope="module")
def ctx():
    context = create_context()
    yield context
    context.release()


@pytest.fixture(scope="module")
def clip():
    """A babbling built-in body in front of a plain grey backdrop, small frames."""
    config = SynthConfig(size=(320, 240), background="plain", noise=0.0, seed=3)
    return plan_clip(generate("babble", 40, seed=1), config), config


def renderer_for(clip_and_config, ctx, **kwargs) -> SuitRenderer:
    clip, config = clip_and_config
    return SuitRenderer(
        clip.body, clip.camera, clip.pattern, clip.backdrop, config.body.skin_rgb, ctx=ctx, **kwargs
    )


def poses(clip_and_config, frames):
    clip, _ = clip_and_config
    pos, rot = forward_kinematics(clip.motion.skeleton, clip.motion.values[frames])
    return skinning_matrices(clip.body, pos, rot), pos, rot


def quiet_look(clip_and_config, index: int) -> FrameLook:
    look = frame_look(*clip_and_config, index)
    look.noise = 0.0
    look.gain = 1.0
    return look


def inside_triangle(points: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(inside, near an edge) for 2D points against a triangle, any winding."""
    sides = []
    for k in range(3):
        a, b = tri[k], tri[(k + 1) % 3]
        edge = b - a
        cross = edge[0] * (points[:, 1] - a[1]) - edge[1] * (points[:, 0] - a[0])
        sides.append(cross / np.linalg.norm(edge))  # signed distance in pixels
    sides = np.stack(sides, axis=1)
    inside = np.all(sides > 0, axis=1) | np.all(sides < 0, axis=1)
    # GL snaps vertices to 1/256 pixel: centres closer than that to an edge may go either way.
    return inside, np.any(np.abs(sides) < 0.02, axis=1)


def test_rasterised_pixels_are_those_whose_centres_project_inside(ctx):
    """GL projection from K reproduces Camera.project to the pixel (centres, rows down, skew)."""
    size = (320, 240)
    K = np.array([[300.0, 4.0, 157.3], [0.0, 310.0, 118.6], [0.0, 0.0, 1.0]])
    angle = np.radians(20)
    R = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    camera = Camera(size, K, R, [5.0, -3.0, 40.0])
    corners_px = np.array([[40.3, 30.7], [270.2, 50.1], [250.6, 200.4], [60.1, 180.9]])
    corners = camera.unproject(corners_px, np.array([200.0, 220.0, 260.0, 240.0]))
    faces = []
    for tri in ((0, 1, 2), (0, 2, 3)):
        a, b, c = corners[list(tri)]
        towards_camera = np.cross(b - a, c - a) @ (camera.center - a) > 0
        faces.append(tri if towards_camera else tri[::-1])  # counter-clockwise from outside
    quad = SimpleNamespace(
        vertices=corners.astype(np.float32),
        normals=np.tile(R[2] * -1.0, (4, 1)).astype(np.float32),
        faces=np.array(faces, dtype=np.int32),
        skin_joints=np.zeros((4, 4), np.int32),
        skin_weights=np.array([[1, 0, 0, 0]] * 4, np.float32),
        face_chart=np.array([-1, -1], np.int32),
        corner_uv_cm=np.zeros((2, 3, 2), np.float32),
        bind_world_pos=np.zeros((1, 3)),
    )
    pattern = SuitPattern(np.zeros((4, 3)), np.zeros((1, 1), np.uint8), np.zeros((1, 2)), 7, 4)
    backdrop = np.full((240, 320, 3), GREY8, np.uint8)
    renderer = SuitRenderer(quad, camera, pattern, backdrop, (0.9, 0.2, 0.1), ctx=ctx, samples=1)
    _, mask = renderer.render(np.eye(4)[None], FrameLook(light=0.0, ambient=1.0))

    rows, cols = np.mgrid[0:240, 0:320]
    centres = np.stack([cols.ravel(), rows.ravel()], axis=1).astype(np.float64)
    projected, _ = camera.project(corners)
    expected = np.zeros(len(centres), bool)
    ambiguous = np.zeros(len(centres), bool)
    for tri in faces:
        inside, near = inside_triangle(centres, projected[list(tri)])
        expected |= inside
        ambiguous |= near
    got = mask.ravel() == 255
    assert expected.sum() > 20000
    assert np.count_nonzero((got != expected) & ~ambiguous) == 0


def test_mask_is_exactly_where_the_body_is_drawn(clip, ctx):
    renderer = renderer_for(clip, ctx, samples=1)
    mats, _, _ = poses(clip, [0, 16, 32])
    for k, index in enumerate((0, 16, 32)):
        rgb, mask = renderer.render(mats[k], quiet_look(clip, index))
        drawn = np.any(rgb != GREY8, axis=2)
        assert mask.sum() > 0
        np.testing.assert_array_equal(drawn, mask == 255)


def test_multisampled_mask_marks_pixels_at_least_half_covered(clip, ctx):
    renderer = renderer_for(clip, ctx, samples=4)
    mats, _, _ = poses(clip, [10])
    rgb, mask = renderer.render(mats[0], quiet_look(clip, 10))
    drawn = np.any(rgb != GREY8, axis=2)
    body = mask == 255
    assert np.all(drawn[body])  # every mask pixel shows body colour
    partly = drawn & ~body
    near_edge = cv2.dilate(mask, np.ones((3, 3), np.uint8)) == 255
    assert np.all(near_edge[partly])  # the rest of the body's colour is only edge blending
    edge_values = rgb[partly]
    assert len(edge_values) > 0  # the silhouette is anti-aliased


def test_back_face_culling_changes_nothing(clip, ctx):
    """The body's faces wind counter-clockwise from outside, as the renderer culls them."""
    mats, _, _ = poses(clip, [5])
    look = quiet_look(clip, 5)
    culled = renderer_for(clip, ctx, samples=1).render(mats[0], look)
    both = renderer_for(clip, ctx, samples=1, cull_back_faces=False).render(mats[0], look)
    np.testing.assert_array_equal(culled[0], both[0])
    np.testing.assert_array_equal(culled[1], both[1])


def test_every_skinned_vertex_projects_inside_the_mask(clip, ctx):
    """The body the GPU skins and projects is the one mirrorfit.body and Camera.project give."""
    body, camera = clip[0].body, clip[0].camera
    renderer = renderer_for(clip, ctx, samples=1)
    frames = [3, 30]
    mats, pos, rot = poses(clip, frames)
    skinned = skin_vertices(body, pos, rot)
    for k, index in enumerate(frames):
        _, mask = renderer.render(mats[k], quiet_look(clip, index))
        pixels, depth = camera.project(skinned[k])
        assert np.all(depth > 0)
        cols = np.clip(np.rint(pixels[:, 0]).astype(int), 0, 319)
        rows = np.clip(np.rint(pixels[:, 1]).astype(int), 0, 239)
        grown = cv2.dilate(mask, np.ones((3, 3), np.uint8))
        assert np.mean(grown[rows, cols] == 255) > 0.999
        # ... and the silhouette is no bigger than the projected vertices' extent.
        ys, xs = np.nonzero(mask)
        assert xs.min() >= pixels[:, 0].min() - 1 and xs.max() <= pixels[:, 0].max() + 1
        assert ys.min() >= pixels[:, 1].min() - 1 and ys.max() <= pixels[:, 1].max() + 1


def test_suit_shows_its_four_hues_90_degrees_apart(clip, ctx):
    config = clip[1]
    palette = suit_palette(config.suit)
    hsv = cv2.cvtColor((palette[None] * 255).round().astype(np.uint8), cv2.COLOR_RGB2HSV_FULL)
    hues = hsv[0, :, 0].astype(float) * 360 / 256
    np.testing.assert_allclose(hues, [90, 180, 270, 0], atol=2)

    mats, _, _ = poses(clip, [0])
    rgb, mask = renderer_for(clip, ctx, samples=1).render(mats[0], quiet_look(clip, 0))
    pixels = rgb[mask == 255]
    hsv = cv2.cvtColor(pixels[None], cv2.COLOR_RGB2HSV_FULL)[0].astype(float)
    saturated = hsv[:, 1] > 120  # the suit (skin is far less saturated)
    hue = hsv[saturated, 0] * 360 / 256
    off = np.min(np.abs(((hue[:, None] - [0, 90, 180, 270]) + 180) % 360 - 180), axis=1)
    assert saturated.mean() > 0.5
    # Shading keeps the hue; the rest are anti-aliased square edges (blends of two suit colours),
    # many at this small size.
    assert np.mean(off < 6) > 0.7
    shares = [np.mean(np.abs(((hue - h) + 180) % 360 - 180) < 6) for h in (90, 180, 270, 0)]
    assert shares[0] > 0.3 and min(shares[1:]) > 0.05  # ground, and all three markers


def test_sensor_noise_is_seeded_per_pixel_and_frame(clip, ctx):
    mats, _, _ = poses(clip, [0])
    renderer = renderer_for(clip, ctx, samples=1, seed=11)
    clean = renderer.render(mats[0], quiet_look(clip, 0))[0].astype(float)
    look = quiet_look(clip, 0)
    look.noise = 3.0
    noisy = renderer.render(mats[0], look)[0].astype(float)
    again = renderer.render(mats[0], look)[0].astype(float)
    look.frame_index = 1
    other_frame = renderer.render(mats[0], look)[0].astype(float)
    assert 2.5 < np.std(noisy - clean) < 3.5
    np.testing.assert_array_equal(noisy, again)
    assert np.mean(noisy != other_frame) > 0.5


def test_gain_and_objects_never_touch_the_mask(clip, ctx):
    mats, _, _ = poses(clip, [8])
    renderer = renderer_for(clip, ctx, samples=1)
    look = quiet_look(clip, 8)
    rgb, mask = renderer.render(mats[0], look)
    look.gain = 1.1
    objects = np.zeros((3, 12), np.float32)
    objects[:, 0:4] = [[160, 120, 200, 150], [60, 60, 30, 30], [250, 200, 40, 20]]  # one covers all
    objects[:, 4:8] = [[0.18, 0.9, 0.9, 1], [0.9, 0.18, 0.18, 0], [0.54, 0.9, 0.18, 2]]
    objects[:, 8:12] = [0.54, 0.18, 0.9, 8]
    look.objects = objects
    rgb2, mask2 = renderer.render(mats[0], look)
    np.testing.assert_array_equal(mask, mask2)
    outside = mask == 0
    assert np.mean(np.any(rgb2[outside] != rgb[outside], axis=1)) > 0.9
    body = mask == 255
    ratio = rgb2[body].astype(float).sum() / rgb[body].astype(float).sum()
    assert 1.08 < ratio < 1.11  # the body sees the same flicker gain, objects stay behind it
