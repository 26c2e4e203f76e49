"""Render a printed checkerboard (one flat quad) over the clip's backdrop and moving objects.

The squares are drawn analytically in the fragment shader and box-filtered over each pixel's
footprint (the integral of a square wave is a triangle wave), so edges and corners are
anti-aliased without MSAA. The board is shaded as flat matte paper under the clip's light,
and the same sensor noise and flicker as the person clips apply (shaders.SENSOR). Alpha is
board coverage (1 board, 0 elsewhere), as the suit renderer's is body coverage.
"""

import cv2
import moderngl
import numpy as np

from mirrorfit.io.camera import Camera
from mirrorfit.render import shaders
from mirrorfit.render.context import create_context
from mirrorfit.render.moving_objects import MovingObjects
from mirrorfit.render.projection import gl_matrix_bytes, projection_from_K, view_from_Rt
from mirrorfit.render.suit_renderer import FrameLook

BOARD_VERTEX = """
#version 330
uniform mat4 u_mvp;  // clip from board coordinates
in vec2 in_xy;
out vec2 v_q;        // board coordinates in squares
uniform float u_square;
void main() {
    v_q = in_xy / u_square;
    gl_Position = u_mvp * vec4(in_xy, 0.0, 1.0);
}
"""

BOARD_FRAGMENT = (
    """
#version 330
uniform vec2 u_corners;  // inner corners along a row, down a column
uniform vec3 u_white;
uniform vec3 u_black;
uniform float u_shade;   // ambient + Lambert of the flat board this frame
in vec2 v_q;
out vec4 f_color;
"""
    + shaders.SENSOR
    + """
// Integral of the square wave that is +1 on [0, 1) and -1 on [1, 2) (period 2).
vec2 tri(vec2 q) { return 1.0 - abs(1.0 - mod(q, 2.0)); }

void main() {
    vec2 w = clamp(fwidth(v_q), vec2(1e-4), vec2(2.0));
    vec2 wave = (tri(v_q + 0.5 * w) - tri(v_q - 0.5 * w)) / w;  // box-filtered square waves
    float black = 0.5 + 0.5 * wave.x * wave.y;                  // black where floor sum is even
    // The squares span [-1, corners] in each axis; the white border lies beyond.
    vec2 inside = min(v_q + 1.0, u_corners - v_q);
    vec2 cover = clamp(inside / w + 0.5, 0.0, 1.0);
    vec3 albedo = mix(u_white, u_black, black * cover.x * cover.y);
    f_color = vec4(sensor(albedo * u_shade), 1.0);
}
"""
)


class BoardRenderer:
    """Owns a GL context; renders the frames of one calibration clip (camera, board fixed)."""

    def __init__(
        self,
        board,  # mirrorfit.synth.board.Board
        camera: Camera,
        backdrop: np.ndarray,
        white: float = 0.85,
        black: float = 0.06,
        seed: int = 0,
        near: float = 5.0,
        far: float = 1e5,
        ctx: moderngl.Context | None = None,
    ):
        self._owns_ctx = ctx is None
        self.ctx = ctx if ctx is not None else create_context()
        ctx = self.ctx
        self.size = camera.image_size
        w, h = self.size
        self.board_prog = ctx.program(vertex_shader=BOARD_VERTEX, fragment_shader=BOARD_FRAGMENT)
        self.scene_prog = ctx.program(
            vertex_shader=shaders.FULLSCREEN_VERTEX, fragment_shader=shaders.SCENE_FRAGMENT
        )
        self.objects = MovingObjects(ctx, (w, h))
        self.programs = (self.board_prog, self.scene_prog, self.objects.program)
        for prog in self.programs:
            prog["u_seed"].value = int(seed) & 0xFFFFFFFF

        x0, y0, x1, y1 = board.printed_extent()
        quad = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y0], [x1, y1], [x0, y1]], "f4")
        self.board_vbo = ctx.buffer(quad.tobytes())
        self.board_vao = ctx.vertex_array(self.board_prog, [(self.board_vbo, "2f", "in_xy")])
        self.scene_vao = ctx.vertex_array(self.scene_prog, [])
        backdrop = np.asarray(backdrop, dtype=np.uint8)
        if backdrop.shape != (h, w, 3):
            raise ValueError(f"backdrop must be {(h, w, 3)}, got {backdrop.shape}")
        rgba = np.dstack([backdrop, np.full((h, w), 255, np.uint8)])
        self.scene_tex = ctx.texture((w, h), 4, np.ascontiguousarray(rgba).tobytes())
        self.scene_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.scene_prog["u_scene"].value = 0

        prog = self.board_prog
        prog["u_square"].value = float(board.square)
        prog["u_corners"].value = (float(board.cols), float(board.rows))
        prog["u_white"].value = (white, white, white)
        prog["u_black"].value = (black, black, black)
        self.view_proj = projection_from_K(camera.K, camera.image_size, near, far) @ view_from_Rt(
            camera.R, camera.t
        )
        self.fbo = ctx.framebuffer([ctx.renderbuffer((w, h), 4)], ctx.depth_renderbuffer((w, h)))

    def render_rgba(self, board_to_world: np.ndarray, look: FrameLook) -> np.ndarray:
        """(H, W, 4) uint8, row 0 = top: RGB, and alpha = board coverage (0 or 255)."""
        ctx = self.ctx
        pose = np.asarray(board_to_world, dtype=np.float64)
        self.board_prog["u_mvp"].write(gl_matrix_bytes(self.view_proj @ pose))
        # The printed side faces -z (board z points into the board).
        normal = -pose[:3, 2] / np.linalg.norm(pose[:3, 2])
        light_dir = np.asarray(look.light_dir, dtype=np.float64)
        light_dir = light_dir / np.linalg.norm(light_dir)
        shade = look.ambient + look.light * max(float(normal @ light_dir), 0.0)
        self.board_prog["u_shade"].value = float(shade)
        for prog in self.programs:
            prog["u_gain"].value = float(look.gain)
            prog["u_noise"].value = float(look.noise)
            prog["u_frame"].value = int(look.frame_index) & 0xFFFFFFFF
        n_objects = self.objects.upload(look.objects)

        self.fbo.use()
        self.fbo.clear(depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<="
        self.board_vao.render(moderngl.TRIANGLES)
        self.scene_tex.use(0)
        self.scene_vao.render(moderngl.TRIANGLES, vertices=3)
        self.objects.draw(n_objects)
        ctx.disable(moderngl.DEPTH_TEST)
        w, h = self.size
        rgba = np.empty((h, w, 4), dtype=np.uint8)
        self.fbo.read_into(rgba, components=4, attachment=0, alignment=1)
        return rgba

    @staticmethod
    def mask_from_coverage(rgba: np.ndarray) -> np.ndarray:
        """(H, W) uint8: 255 on the board, 0 elsewhere."""
        return cv2.threshold(cv2.extractChannel(rgba, 3), 127, 255, cv2.THRESH_BINARY)[1]

    @staticmethod
    def rgb_of(rgba: np.ndarray) -> np.ndarray:
        return cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)

    def release(self) -> None:
        if self._owns_ctx:
            self.ctx.release()
            return
        self.objects.release()
        for obj in (
            self.fbo,
            *self.fbo.color_attachments,
            self.fbo.depth_attachment,
            self.board_vao,
            self.scene_vao,
            self.board_vbo,
            self.scene_tex,
            self.board_prog,
            self.scene_prog,
        ):
            obj.release()

    def __enter__(self) -> "BoardRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.release()
