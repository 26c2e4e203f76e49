"""The garment renderer and the blend on hand-made scenes: where pixels land, colour, texture,
lighting of both faces, lens distortion, and the depth-only occluder."""

import cv2
import numpy as np
import pytest

from mirrorfit.composite.blend import over, over_i420
from mirrorfit.io.camera import Camera
from mirrorfit.render.garment_renderer import GarmentLook, GarmentRenderer

SIZE = (320, 240)


def camera(dist=(0, 0, 0, 0, 0)) -> Camera:
    """A camera at the origin looking down +z (x right, y down), 0.01 m per world unit."""
    K = [[300.0, 0, 159.5], [0, 300.0, 119.5], [0, 0, 1]]
    return Camera(SIZE, K, np.eye(3), np.zeros(3), dist=dist)


def grid(x0, x1, y0, y1, z, n=24, flip=False):
    """A flat (n x n)-cell sheet at depth z, with UVs u along x and v along y."""
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    verts = np.stack([x0 + u * (x1 - x0), y0 + v * (y1 - y0), np.full_like(u, z)], -1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)]).reshape(-1, 3)
    if flip:
        faces = faces[:, ::-1]
    uvs = np.stack([u, v], -1).reshape(-1, 2)
    return verts.reshape(-1, 3).astype(np.float32), faces.astype(np.int32), uvs.astype(np.float32)


def full_layer(renderer, positions, mats=None) -> np.ndarray:
    """The renderer's premultiplied layer placed in a frame-sized RGBA image."""
    image = np.zeros((SIZE[1], SIZE[0], 4), np.uint8)
    result = renderer.render(positions, mats)
    if result is not None:
        (x, y, w, h), rgba = result
        image[y : y + h, x : x + w] = rgba
    return image


def projected_box(cam, positions):
    px, _ = cam.project(positions)
    return px.min(axis=0), px.max(axis=0)


def test_pixels_land_where_the_sheet_projects_and_nowhere_else():
    cam = camera()
    verts, faces, uvs = grid(-30, 30, -20, 20, 300)
    with GarmentRenderer(cam, faces, uvs, samples=4) as renderer:
        alpha = full_layer(renderer, verts)[..., 3]
    lo, hi = projected_box(cam, verts)  # x 129.5..189.5, y 99.5..139.5
    ys, xs = np.nonzero(alpha >= 128)
    assert abs(xs.min() - lo[0]) <= 1 and abs(xs.max() - hi[0]) <= 1
    assert abs(ys.min() - lo[1]) <= 1 and abs(ys.max() - hi[1]) <= 1
    inner = alpha[int(lo[1]) + 2 : int(hi[1]) - 1, int(lo[0]) + 2 : int(hi[0]) - 1]
    assert (inner == 255).all()
    # Anti-aliased: a slanted edge gives partial coverage, not just 0 and 255.
    slanted = verts.copy()
    slanted[:, 0] += 0.3 * slanted[:, 1]
    with GarmentRenderer(cam, faces, uvs, samples=4) as renderer:
        alpha = full_layer(renderer, slanted)[..., 3]
    partial = np.count_nonzero((alpha > 20) & (alpha < 235))
    assert partial > 40


def test_colour_lighting_and_both_faces_are_shaded():
    cam = camera()
    look = GarmentLook(rgb=(0.2, 0.4, 0.9))
    verts, toward, uvs = grid(-30, 30, -20, 20, 300, flip=True)  # normals toward the camera
    with GarmentRenderer(cam, toward, uvs, look, samples=1) as renderer:
        front = full_layer(renderer, verts)[120, 160, :3].astype(float)
    _, away, _ = grid(-30, 30, -20, 20, 300)
    with GarmentRenderer(cam, away, uvs, look, samples=1) as renderer:
        back = full_layer(renderer, verts)[120, 160, :3].astype(float)
    # The colour's hue, lit (brighter than ambient alone) from the camera's side.
    assert front[2] > front[1] > front[0] > 0
    assert front[2] > 0.9 * 255 * 0.35 * 1.5
    # The sheet's other side is lit too (both faces), and darker (the garment's inside).
    assert back[2] > 40 and np.allclose(back / front, look.inner, atol=0.05)


def test_texture_follows_the_uvs():
    cam = camera()
    texture = np.zeros((8, 8, 3), np.uint8)
    texture[:, :4] = (255, 0, 0)  # u < 0.5 red
    texture[:, 4:] = (0, 0, 255)  # u > 0.5 blue
    verts, faces, uvs = grid(-30, 30, -20, 20, 300, flip=True)  # its outside toward the camera
    look = GarmentLook(texture=texture, ambient=1.0, diffuse=0.0)
    with GarmentRenderer(cam, faces, uvs, look, samples=1) as renderer:
        layer = full_layer(renderer, verts)
    left, right = layer[120, 140, :3], layer[120, 180, :3]
    assert left[0] > 200 and left[2] < 40
    assert right[2] > 200 and right[0] < 40


def test_lens_distortion_moves_pixels_as_the_camera_projects():
    dist = (-0.35, 0.1, 0.0, 0.0, 0.0)
    verts, faces, uvs = grid(40, 80, 30, 70, 200, n=32)  # off-centre: distortion shows
    for cam in (camera(), camera(dist)):
        with GarmentRenderer(cam, faces, uvs, samples=4) as renderer:
            alpha = full_layer(renderer, verts)[..., 3] >= 128
        lo, hi = projected_box(cam, verts)
        ys, xs = np.nonzero(alpha)
        assert abs(xs.max() - hi[0]) <= 1.5 and abs(ys.max() - hi[1]) <= 1.5
        assert abs(xs.min() - lo[0]) <= 1.5 and abs(ys.min() - lo[1]) <= 1.5
    assert hi[0] < projected_box(camera(), verts)[1][0] - 5  # barrel: pulled in visibly


def test_blend_is_premultiplied_over_inside_the_box_only():
    frame = np.full((10, 12, 3), 100, np.uint8)
    rgba = np.zeros((4, 5, 4), np.uint8)
    rgba[..., 3] = 255
    rgba[..., 0] = 255
    rgba[1, 1] = (100, 0, 0, 128)  # half covered, premultiplied
    over(frame, (3, 2, 5, 4), rgba)
    assert (frame[2:6, 3:8][[0, 3]] == (255, 0, 0)).all()
    assert tuple(frame[3, 4]) == (150, 50, 50)
    assert (frame[:2] == 100).all() and (frame[:, :3] == 100).all() and (frame[:, 8:] == 100).all()


def test_i420_blend_equals_the_rgb_blend_converted():
    rng = np.random.default_rng(0)
    rgb = cv2.GaussianBlur(rng.integers(0, 256, (60, 80, 3), dtype=np.uint8), (9, 9), 3)
    rgba = np.zeros((30, 40, 4), np.uint8)
    rgba[..., 3] = np.linspace(0, 255, 40).astype(np.uint8)[None]  # coverage ramp
    rgba[..., :3] = (rgba[..., 3:4].astype(np.float32) * [0.9, 0.2, 0.1]).astype(np.uint8)
    expected = rgb.copy()
    over(expected, (10, 20, 40, 30), rgba)
    frame = cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420)
    over_i420(frame, (10, 20, 40, 30), rgba)
    reference = cv2.cvtColor(expected, cv2.COLOR_RGB2YUV_I420).astype(int)
    assert np.abs(frame.astype(int) - reference).max() <= 2  # two roundings either way
    untouched = cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420)
    assert (frame[:20] == untouched[:20]).all()  # luma rows above the box
    with pytest.raises(ValueError, match="even"):
        over_i420(frame, (11, 20, 40, 30), rgba)


class SheetBody:
    """A minimal 'body' for the depth pass: a rigid sheet skinned to one influence."""

    def __init__(self, verts, faces):
        self.vertices = verts
        self.faces = faces
        self.skin_joints = np.zeros((len(verts), 4), np.int32)
        self.skin_weights = np.tile(np.float32([1, 0, 0, 0]), (len(verts), 1))
        self.n_influences = 1


@pytest.mark.parametrize("behind", [False, True])
def test_body_in_front_hides_the_garment_and_is_never_drawn(behind):
    cam = camera()
    verts, faces, uvs = grid(-30, 30, -20, 20, 300)
    occluder_z = 400 if behind else 250
    body_verts, body_faces, _ = grid(-10, 10, -40, 40, occluder_z, n=4, flip=True)
    body = SheetBody(body_verts, body_faces)
    mats = np.eye(4, dtype=np.float32)[None]
    with GarmentRenderer(cam, faces, uvs, samples=4, body=body, body_push=1.0) as renderer:
        layer = full_layer(renderer, verts, mats)
    alpha = layer[..., 3]
    lo, hi = projected_box(cam, body_verts)
    strip = alpha[100:140, int(lo[0]) + 2 : int(hi[0]) - 1]  # the occluder's columns
    if behind:
        assert (strip == 255).all()
    else:
        assert (strip == 0).all() and (layer[100:140, int(lo[0]) + 2 : int(hi[0]) - 1] == 0).all()
    assert (alpha[100:140, 135:145] == 255).all()  # beside it the garment shows
    assert (alpha[50:90, 155:165] == 0).all()  # the occluder itself leaves no colour


def test_body_push_keeps_cloth_just_inside_the_body_visible():
    cam = camera()
    verts, faces, uvs = grid(-30, 30, -20, 20, 300)
    body_verts, body_faces, _ = grid(-10, 10, -40, 40, 299.6, n=4, flip=True)  # 4 mm in front
    mats = np.eye(4, dtype=np.float32)[None]
    body = SheetBody(body_verts, body_faces)
    for push, visible in ((0.0, False), (1.0, True)):
        with GarmentRenderer(cam, faces, uvs, samples=1, body=body, body_push=push) as renderer:
            alpha = full_layer(renderer, verts, mats)[..., 3]
        assert (alpha[110:130, 155:165] == 255).all() == visible


def test_out_of_view_gives_nothing():
    verts, faces, uvs = grid(-30, 30, -20, 20, 300)
    verts[:, 0] += 10000
    with GarmentRenderer(camera(), faces, uvs, samples=2) as renderer:
        assert renderer.render(verts) is None
