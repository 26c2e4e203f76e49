"""Render a skinned body in a marker suit over a backdrop, with exact coverage masks.

Per frame: the body (skinned in the vertex shader, suit pattern in the fragment shader, back
faces culled), then the backdrop and the moving objects at the far plane (the depth test keeps
them off the body), into one RGBA target whose alpha is body coverage (1 body, 0 elsewhere).
Framebuffer row r is image row r, so the readback is top-down as OpenCV expects.

Anti-aliasing: on llvmpipe, 4x MSAA over the whole 1440x1080 frame costs about three times the
rest of the frame (per-sample writes and the resolve scale with the frame, not the body). So
the frame is drawn once without MSAA, and again with MSAA only inside the body's screen box
(scissor), which is then resolved (blit) over the first image. Alpha becomes the share of each
pixel's samples covered by the body; the mask is alpha >= 1/2. Pixels outside the box hold no
body, and if the box ever missed a part, that part would simply stay aliased: the mask is exact
either way.

Truth ids: the frame's first (full, single-sample) pass also writes each pixel's surface id into
a 16-bit integer target (see shaders.py: skin, suit ground, square k), read back beside the
colour; `square_stats` reduces it to each square's visible area and centroid, `skin_mask`
to the bare skin's mask. With MSAA the ids stay those of the pixel centres.
"""

from dataclasses import dataclass, field

import cv2
import moderngl
import numpy as np

from mirrorfit.io.camera import Camera
from mirrorfit.render import shaders
from mirrorfit.render.context import create_context
from mirrorfit.render.moving_objects import MovingObjects
from mirrorfit.render.projection import gl_matrix_bytes, projection_from_K, view_from_Rt

BOX_VERTICES = 800  # vertices skinned on the CPU per frame to bound the body on screen


@dataclass
class SuitPattern:
    """What the fragment shader needs to paint the suit (built by mirrorfit.synth.suit)."""

    palette_rgb: np.ndarray  # (4, 3) 0..1: ground, then the three marker colours
    cells: np.ndarray  # (rows, cols) uint8: marker colour index 0..2 per packed suit cell
    cell_base: np.ndarray  # (n_charts, 2) int32: chart cell (u, v) + base = (col, row) in cells
    pitch_cm: float  # square + gap
    square_cm: float
    max_filter_cm: float = 1.5


@dataclass
class FrameLook:
    """Everything that changes per frame besides the pose."""

    light_dir: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    light: float = 0.8  # Lambert term scale
    ambient: float = 0.35
    gain: float = 1.0  # global light flicker
    noise: float = 0.0  # sensor noise standard deviation in 8-bit levels
    frame_index: int = 0
    objects: np.ndarray | None = None  # (N, OBJECT_FIELDS) moving objects, drawn in order


def expand_corners(body, pattern: SuitPattern) -> bytes:
    """Interleaved per-corner vertex data (3T vertices), so each corner carries its face's uv."""
    corners = np.asarray(body.faces, dtype=np.int64).reshape(-1)
    chart = np.repeat(np.asarray(body.face_chart, dtype=np.int32), 3)
    base = np.zeros((corners.size, 2), dtype=np.int32)
    suited = chart >= 0
    base[suited] = np.asarray(pattern.cell_base, dtype=np.int32)[chart[suited]]
    record = np.dtype(
        [
            ("pos", np.float32, 3),
            ("normal", np.float32, 3),
            ("joints", np.int32, 4),
            ("weights", np.float32, 4),
            ("uv", np.float32, 2),
            ("chart", np.int32),
            ("base", np.int32, 2),
        ]
    )
    data = np.empty(corners.size, dtype=record)
    data["pos"] = np.asarray(body.vertices, dtype=np.float32)[corners]
    data["normal"] = np.asarray(body.normals, dtype=np.float32)[corners]
    data["joints"] = np.asarray(body.skin_joints, dtype=np.int32)[corners]
    data["weights"] = np.asarray(body.skin_weights, dtype=np.float32)[corners]
    data["uv"] = np.asarray(body.corner_uv_cm, dtype=np.float32).reshape(-1, 2)
    data["chart"] = chart
    data["base"] = base
    return data.tobytes()


def coverage_threshold(samples: int) -> int:
    """The 8-bit resolved coverage at and above which at least half the samples were body."""
    needed = (samples + 1) // 2
    return int(np.ceil((needed - 0.5) / samples * 255.0))


def square_stats(ids: np.ndarray, n_squares: int) -> tuple[np.ndarray, np.ndarray]:
    """(area (n,) int64, centroid (n, 2) float64 x, y) of each square's pixels in `ids`."""
    flat = ids.reshape(-1)
    where = np.flatnonzero(flat >= shaders.ID_FIRST_SQUARE)
    square = flat[where].astype(np.int64) - shaders.ID_FIRST_SQUARE
    area = np.bincount(square, minlength=n_squares)[:n_squares]
    rows, cols = np.divmod(where, ids.shape[1])
    sum_x = np.bincount(square, weights=cols, minlength=n_squares)[:n_squares]
    sum_y = np.bincount(square, weights=rows, minlength=n_squares)[:n_squares]
    seen = np.maximum(area, 1)
    return area, np.stack([sum_x / seen, sum_y / seen], axis=1)


class SuitRenderer:
    """Owns a GL context; renders the frames of one clip (mesh, camera, suit and backdrop fixed).

    body: anything with the BodyModel mesh fields (vertices, normals, faces, skin_joints,
    skin_weights, face_chart, corner_uv_cm, bind_world_pos). backdrop: (H, W, 3) uint8 image
    of the frame's size, row 0 = top.
    """

    def __init__(
        self,
        body,
        camera: Camera,
        pattern: SuitPattern,
        backdrop: np.ndarray,
        skin_rgb: tuple[float, float, float],
        samples: int = 1,
        seed: int = 0,
        near: float = 10.0,
        far: float = 1e5,
        cull_back_faces: bool = True,
        ctx: moderngl.Context | None = None,
    ):
        self._owns_ctx = ctx is None
        self.ctx = ctx if ctx is not None else create_context()
        ctx = self.ctx
        self.size = camera.image_size
        w, h = self.size
        self.samples = max(1, min(int(samples), ctx.max_samples))
        self.cull_back_faces = cull_back_faces
        # Skinning influences: the joints, then the body's twist and bend helpers (if any).
        self.n_influences = int(
            getattr(body, "n_influences", np.asarray(body.bind_world_pos).shape[0])
        )
        self.mask_threshold = coverage_threshold(self.samples)

        self.body_prog = ctx.program(
            vertex_shader=shaders.BODY_VERTEX, fragment_shader=shaders.BODY_FRAGMENT
        )
        self.scene_prog = ctx.program(
            vertex_shader=shaders.FULLSCREEN_VERTEX, fragment_shader=shaders.SCENE_FRAGMENT
        )
        self.objects = MovingObjects(ctx, (w, h))
        self.programs = (self.body_prog, self.scene_prog, self.objects.program)
        for prog in self.programs:
            prog["u_seed"].value = int(seed) & 0xFFFFFFFF

        self.body_vbo = ctx.buffer(expand_corners(body, pattern))
        self.body_vao = ctx.vertex_array(
            self.body_prog,
            [
                (
                    self.body_vbo,
                    "3f 3f 4i 4f 2f 1i 2i",
                    "in_pos",
                    "in_normal",
                    "in_joints",
                    "in_weights",
                    "in_uv",
                    "in_chart",
                    "in_cell_base",
                )
            ],
        )
        self.scene_vao = ctx.vertex_array(self.scene_prog, [])

        self.skin_tex = ctx.texture((4, self.n_influences), 4, dtype="f4")
        self.skin_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        cells = np.ascontiguousarray(pattern.cells, dtype=np.uint8)
        self.layout_tex = ctx.texture(
            (cells.shape[1], cells.shape[0]), 1, cells.tobytes(), dtype="u1"
        )
        self.layout_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        backdrop = np.asarray(backdrop, dtype=np.uint8)
        if backdrop.shape != (h, w, 3):
            raise ValueError(f"backdrop must be {(h, w, 3)}, got {backdrop.shape}")
        rgba = np.empty((h, w, 4), dtype=np.uint8)
        rgba[..., :3] = backdrop
        rgba[..., 3] = 255
        self.scene_tex = ctx.texture((w, h), 4, rgba.tobytes())
        self.scene_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)

        prog = self.body_prog
        mvp = projection_from_K(camera.K, camera.image_size, near, far) @ view_from_Rt(
            camera.R, camera.t
        )
        prog["u_mvp"].write(gl_matrix_bytes(mvp))
        prog["u_skin"].value = 0
        prog["u_layout"].value = 1
        prog["u_palette"].write(np.asarray(pattern.palette_rgb, dtype=np.float32).tobytes())
        prog["u_skin_rgb"].value = tuple(float(c) for c in skin_rgb)
        prog["u_pitch"].value = float(pattern.pitch_cm)
        prog["u_square"].value = float(pattern.square_cm)
        prog["u_max_filter"].value = float(pattern.max_filter_cm)
        self.scene_prog["u_scene"].value = 2

        colour = ctx.renderbuffer((w, h), 4)
        depth = ctx.depth_renderbuffer((w, h))
        self.id_buffer = ctx.renderbuffer((w, h), 1, dtype="u2")
        self.fbo = ctx.framebuffer([colour, self.id_buffer], depth)
        # The MSAA resolve must not touch the integer target: it blits into the colour alone.
        self.colour_fbo = ctx.framebuffer([colour], depth)
        self.n_squares = int(np.asarray(pattern.cells).size)
        if self.n_squares + shaders.ID_FIRST_SQUARE > 0xFFFF:
            raise ValueError(f"{self.n_squares} suit squares do not fit 16-bit surface ids")
        self.msaa_fbo = None
        if self.samples > 1:
            self.msaa_fbo = ctx.framebuffer(
                [ctx.renderbuffer((w, h), 4, samples=self.samples)],
                ctx.depth_renderbuffer((w, h), samples=self.samples),
            )
        self.mvp = mvp
        self.near = near
        # A spread subset of the vertices bounds the body on screen each frame.
        stride = max(1, len(body.vertices) // BOX_VERTICES)
        verts = np.asarray(body.vertices[::stride], dtype=np.float64)
        self._box_verts = np.concatenate([verts, np.ones((len(verts), 1))], axis=1)
        self._box_joints = np.asarray(body.skin_joints[::stride], dtype=np.int64)
        self._box_weights = np.asarray(body.skin_weights[::stride], dtype=np.float64)

    def body_box(self, skin_matrices: np.ndarray) -> tuple[int, int, int, int] | None:
        """Screen box (x, y, width, height) holding the body, with a margin; None if off screen."""
        w, h = self.size
        mats = np.asarray(skin_matrices, dtype=np.float64)[self._box_joints]  # (n, 4, 4, 4)
        moved = np.einsum("nkab,nb->nka", mats, self._box_verts)
        world = np.einsum("nk,nka->na", self._box_weights, moved)
        clip = world @ self.mvp.T
        if np.any(clip[:, 3] <= self.near):
            return (0, 0, w, h)  # part of the body is at or behind the camera: no bound
        x = (clip[:, 0] / clip[:, 3] + 1.0) * 0.5 * w
        y = (clip[:, 1] / clip[:, 3] + 1.0) * 0.5 * h
        pad = 6.0 + 0.03 * max(x.max() - x.min(), y.max() - y.min())
        x0, x1 = int(max(0, np.floor(x.min() - pad))), int(min(w, np.ceil(x.max() + pad)))
        y0, y1 = int(max(0, np.floor(y.min() - pad))), int(min(h, np.ceil(y.max() + pad)))
        if x1 <= x0 or y1 <= y0:
            return None
        return (x0, y0, x1 - x0, y1 - y0)

    def render_rgba(self, skin_matrices: np.ndarray, look: FrameLook) -> np.ndarray:
        """(H, W, 4) uint8, row 0 = top: RGB, and alpha = the body's share of the pixel (0..255).

        skin_matrices: (n_influences, 4, 4) world-from-bind matrices of the skinning influences.
        The frame's surface ids stay in the id target until the next frame (`read_ids`).
        """
        ctx = self.ctx
        mats = np.asarray(skin_matrices, dtype=np.float32).reshape(self.n_influences, 4, 4)
        self.skin_tex.write(np.ascontiguousarray(mats.transpose(0, 2, 1)).tobytes())
        light_dir = np.asarray(look.light_dir, dtype=np.float64)
        light_dir = light_dir / np.linalg.norm(light_dir)
        self.body_prog["u_light_dir"].value = tuple(float(c) for c in light_dir)
        self.body_prog["u_light"].value = float(look.light)
        self.body_prog["u_ambient"].value = float(look.ambient)
        for prog in self.programs:
            prog["u_gain"].value = float(look.gain)
            prog["u_noise"].value = float(look.noise)
            prog["u_frame"].value = int(look.frame_index) & 0xFFFFFFFF
        n_objects = self.objects.upload(look.objects)

        self.fbo.scissor = None
        self._draw(self.fbo, n_objects)
        box = None if self.msaa_fbo is None else self.body_box(mats)
        if box is not None:
            self.msaa_fbo.scissor = box
            self._draw(self.msaa_fbo, n_objects)
            self.colour_fbo.scissor = box
            self.colour_fbo.use()  # the blit below is scissored to the box too
            ctx.copy_framebuffer(self.colour_fbo, self.msaa_fbo)
            self.colour_fbo.scissor = None
        w, h = self.size
        rgba = np.empty((h, w, 4), dtype=np.uint8)
        self.fbo.read_into(rgba, components=4, attachment=0, alignment=1)
        return rgba

    def read_ids(self) -> np.ndarray:
        """(H, W) uint16 surface ids of the last rendered frame (shaders.py: 0 none, 1 skin,
        2 suit ground, 3 + k square k), row 0 = top."""
        w, h = self.size
        ids = np.empty((h, w), dtype=np.uint16)
        self.fbo.read_into(ids, components=1, attachment=1, alignment=1, dtype="u2")
        return ids

    def render_with_ids(
        self, skin_matrices: np.ndarray, look: FrameLook
    ) -> tuple[np.ndarray, np.ndarray]:
        """`render_rgba`'s image and `read_ids`' ids of the same frame."""
        rgba = self.render_rgba(skin_matrices, look)
        return rgba, self.read_ids()

    def _draw(self, fbo: moderngl.Framebuffer, n_objects: int) -> None:
        ctx = self.ctx
        fbo.use()
        fbo.clear(depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<="
        if self.cull_back_faces:
            # Faces are counter-clockwise from outside; the y-down projection mirrors them.
            ctx.front_face = "cw"
            ctx.enable(moderngl.CULL_FACE)
        self.skin_tex.use(0)
        self.layout_tex.use(1)
        self.body_vao.render(moderngl.TRIANGLES)
        ctx.disable(moderngl.CULL_FACE)
        self.scene_tex.use(2)
        self.scene_vao.render(moderngl.TRIANGLES, vertices=3)
        self.objects.draw(n_objects)
        ctx.disable(moderngl.DEPTH_TEST)

    def mask_from_coverage(self, rgba: np.ndarray) -> np.ndarray:
        """(H, W) uint8: 255 where at least half of the pixel's samples are body, else 0."""
        alpha = cv2.extractChannel(rgba, 3)
        return cv2.threshold(alpha, self.mask_threshold - 1, 255, cv2.THRESH_BINARY)[1]

    @staticmethod
    def skin_mask(ids: np.ndarray) -> np.ndarray:
        """(H, W) uint8: 255 where bare skin is seen, else 0."""
        return cv2.compare(ids, shaders.ID_SKIN, cv2.CMP_EQ)

    def square_stats(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per suit square: visible pixel count (n,) and pixel centroid (n, 2) x, y (0 where
        unseen), from the ids of one frame."""
        return square_stats(ids, self.n_squares)

    @staticmethod
    def rgb_of(rgba: np.ndarray) -> np.ndarray:
        return cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)

    def render(self, skin_matrices: np.ndarray, look: FrameLook) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 and mask (H, W) uint8 in {0, 255}, both row 0 = top."""
        rgba = self.render_rgba(skin_matrices, look)
        return self.rgb_of(rgba), self.mask_from_coverage(rgba)

    def release(self) -> None:
        """Free the GL resources (and the context, when the renderer made it)."""
        if self._owns_ctx:
            self.ctx.release()
            return
        fbos = [self.fbo] + ([self.msaa_fbo] if self.msaa_fbo is not None else [])
        attachments = [a for f in fbos for a in (*f.color_attachments, f.depth_attachment)]
        fbos.append(self.colour_fbo)  # shares the first framebuffer's attachments
        self.objects.release()
        vaos = (self.body_vao, self.scene_vao)
        buffers = (self.body_vbo,)
        textures = (self.skin_tex, self.layout_tex, self.scene_tex)
        programs = (self.body_prog, self.scene_prog)
        for obj in (*fbos, *attachments, *vaos, *buffers, *textures, *programs):
            obj.release()

    def __enter__(self) -> "SuitRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.release()
