"""Lens distortion: points round-trip through the lens, rendered frames and masks are remapped
the way `Camera.project` bends points, and `synth --distortion` writes it into camera.json."""

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from cli.main import main
from mirrorfit.errors import ConfigError
from mirrorfit.io.bvh import write_bvh
from mirrorfit.io.camera import Camera, read_camera
from mirrorfit.skeleton.pose_vector import undistort_pixels
from mirrorfit.skeleton.procedural import generate
from mirrorfit.synth.camera_fit import intrinsics
from mirrorfit.synth.lens import make_lens, undistort_points


def lens_camera(k1=-0.12, k2=0.05, size=(640, 480), p=(0.0, 0.0)) -> Camera:
    return Camera(
        image_size=size,
        K=intrinsics(size, 50.0),
        R=np.eye(3),
        t=np.zeros(3),
        dist=[k1, k2, p[0], p[1], 0.0],
    )


def points_in_view(camera: Camera, n: int, rng) -> np.ndarray:
    """World points whose pinhole projection covers the whole frame (corners included)."""
    w, h = camera.image_size
    pixels = rng.uniform([0, 0], [w - 1, h - 1], (n, 2))
    depth = rng.uniform(100, 500, n)
    return camera.unproject(pixels, depth)


@pytest.mark.parametrize("p", [(0.0, 0.0), (0.001, -0.0015)])
def test_distort_then_undistort_round_trips(p):
    camera = lens_camera(p=p)
    pinhole = Camera(camera.image_size, camera.K, camera.R, camera.t)
    world = points_in_view(pinhole, 500, np.random.default_rng(0))
    distorted, _ = camera.project(world)
    ideal, _ = pinhole.project(world)
    assert np.abs(distorted - ideal).max() > 5  # the lens moves the frame's corners visibly
    assert np.abs(undistort_points(camera, distorted) - ideal).max() < 1e-6
    assert np.abs(undistort_pixels(camera, distorted) - ideal).max() < 1e-6


def test_pinhole_needs_no_lens():
    assert make_lens(lens_camera(0.0, 0.0)) is None


def test_barrel_lens_renders_a_wider_canvas():
    camera = lens_camera(-0.12, 0.05)
    lens = make_lens(camera)
    w, h = camera.image_size
    left, top, right, bottom = lens.pad
    assert min(lens.pad) > 0 and lens.render_camera.image_size == (
        w + left + right,
        h + top + bottom,
    )
    assert np.allclose(lens.render_camera.K[:2, 2], camera.K[:2, 2] + [left, top])
    assert not np.any(lens.render_camera.dist)
    backdrop = np.zeros((h, w, 3), np.uint8)
    assert lens.pad_image(backdrop).shape == (h + top + bottom, w + left + right, 3)


def blob_centroids(image: np.ndarray, n: int) -> np.ndarray:
    _, labels, stats, centroids = cv2.connectedComponentsWithStats((image > 40).astype(np.uint8))
    order = np.argsort(-stats[1:, cv2.CC_STAT_AREA])[:n] + 1
    weights = image.astype(np.float64)
    out = []
    for label in order:
        ys, xs = np.nonzero(labels == label)
        wgt = weights[ys, xs]
        out.append([np.sum(xs * wgt) / wgt.sum(), np.sum(ys * wgt) / wgt.sum()])
    return np.array(out)


def test_remapped_frame_puts_points_where_the_camera_projects_them():
    """Dots drawn at their pinhole positions on the render canvas land, after the remap, where
    Camera.project (with the lens) puts the same world points."""
    camera = lens_camera(-0.12, 0.05)
    lens = make_lens(camera)
    rng = np.random.default_rng(1)
    world = points_in_view(camera, 12, rng)
    target, _ = camera.project(world)
    inside = np.all((target > 25) & (target < np.array(camera.image_size) - 25), axis=1)
    world, target = world[inside], target[inside]
    on_canvas, _ = lens.render_camera.project(world)
    cw, ch = lens.render_camera.image_size
    ys, xs = np.mgrid[0:ch, 0:cw]
    canvas = np.zeros((ch, cw), np.float64)
    for u, v in on_canvas:
        canvas += 250 * np.exp(-((xs - u) ** 2 + (ys - v) ** 2) / (2 * 2.0**2))
    observed = lens.remap(np.clip(canvas, 0, 255).astype(np.uint8))
    found = blob_centroids(observed, len(target))
    gaps = np.linalg.norm(found[:, None] - target[None], axis=-1).min(axis=1)
    assert len(found) == len(target) and gaps.max() < 0.15


def test_mask_is_remapped_with_the_frame():
    camera = lens_camera(-0.2, 0.0)
    lens = make_lens(camera)
    cw, ch = lens.render_camera.image_size
    rgba = np.zeros((ch, cw, 4), np.uint8)
    rgba[..., 3] = 255  # the whole canvas covered: the whole observed frame is covered
    assert lens.remap(rgba)[..., 3].min() == 255
    mask = np.zeros((ch, cw), np.uint8)
    mask[:, : cw // 2] = 255
    observed = lens.remap_mask(mask)
    assert set(np.unique(observed)) <= {0, 255}
    # An observed pixel is covered exactly when the ideal pixel it shows lies left of the edge.
    w, h = camera.image_size
    ys, xs = np.mgrid[0:h, 0:w]
    ideal_x = undistort_points(camera, np.stack([xs, ys], -1).astype(np.float64))[..., 0]
    beyond_edge = ideal_x + lens.pad[0] - (cw // 2 - 0.5)
    clear = np.abs(beyond_edge) > 0.5  # away from the edge's own pixels
    assert np.array_equal((observed > 0)[clear], (beyond_edge < 0)[clear])
    assert 0.3 < np.mean(observed > 0) < 0.7


def test_folding_lens_is_refused():
    with pytest.raises(ConfigError, match="folds"):
        make_lens(lens_camera(-0.9, 0.0))


@pytest.fixture(scope="module")
def bvh(tmp_path_factory):
    path = tmp_path_factory.mktemp("motion") / "wave.bvh"
    write_bvh(path, generate("wave", 8, seed=0))
    return path


def test_synth_renders_through_the_lens(bvh, tmp_path):
    def synth(out, *extra):
        args = ["synth", "--motion", bvh, "--out", out, "--size", "320x240", "--fps", "10"]
        result = CliRunner().invoke(main, [*map(str, args), "--background", "plain", *extra])
        assert result.exit_code == 0, result.output
        return out

    pinhole = synth(tmp_path / "pinhole")
    barrel = synth(tmp_path / "barrel", "--distortion", "-0.3,0.05")
    camera = read_camera(barrel / "camera.json")
    assert np.allclose(camera.dist, [-0.3, 0.05, 0, 0, 0])
    assert json.loads((barrel / "meta.json").read_text())["config"]["distortion"] == [-0.3, 0.05]
    assert not np.any(read_camera(pinhole / "camera.json").dist)
    for name in ("000000.png", "000002.png"):
        a = cv2.imread(str(pinhole / "masks" / name), 0) > 0
        b = cv2.imread(str(barrel / "masks" / name), 0) > 0
        assert b.sum() < 0.99 * a.sum()  # barrel distortion shrinks the body towards the centre
        # ... and the body's pixels stay where the lens maps the pinhole's.
        lens = make_lens(camera)
        pad = lens.pad_image(a.astype(np.uint8) * 255)
        assert np.mean(lens.remap_mask(pad)[b] > 0) > 0.9


def test_synth_refuses_a_malformed_distortion(bvh, tmp_path):
    result = CliRunner().invoke(
        main, ["synth", "--motion", str(bvh), "--out", str(tmp_path / "c"), "--distortion", "x"]
    )
    assert result.exit_code == 1 and "K1,K2" in result.output


def test_label_images_keep_their_labels():
    camera = lens_camera(-0.12, 0.05)
    lens = make_lens(camera)
    cw, ch = lens.render_camera.image_size
    stripes = np.arange(cw)[None, :] // 40 % 2 * 6 * np.ones((ch, 1))
    labels = stripes.astype(np.uint8)  # labels 0 and 6 side by side
    observed = lens.remap_labels(labels)
    assert observed.shape == (camera.image_size[1], camera.image_size[0])
    assert set(np.unique(observed)) == {0, 6}  # no blended, in-between labels
    assert len(np.unique(lens.remap(labels))) > 2  # (as bilinear remapping would give)
