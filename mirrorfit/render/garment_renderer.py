"""Render a simulated garment from a calibrated camera, the posed body a depth-only occluder.

Per frame the garment mesh (positions from cloth.npz, normals recomputed) is drawn lit and
coloured or textured into a multisampled target, after the skinned body has been drawn into
the depth buffer only: where a limb is in front of the garment it hides it, and the pixel keeps
the input video. The target covers only the garment's screen box (the projection maps the box
onto it), and only that box is resolved and read back: on llvmpipe the cost of MSAA, the
resolve and the readback follows the target's size, and the garment covers a small part of a
1440x1080 frame. Within the box the cost follows the triangle count (hence composite's choice
of the proxy mesh for small garments).

The result is premultiplied RGBA of the box: colour times coverage, alpha = the share of the
pixel's samples covered by visible garment, ready to blend with mirrorfit.composite.blend.

Lens distortion (OpenCV k1 k2 p1 p2 k3) is applied per vertex in the vertex shader; the
garment's edges are a centimetre or less, so straight edges between distorted vertices stay
within a fraction of a pixel of the true curves.
"""

from dataclasses import dataclass

import moderngl
import numpy as np
from scipy import sparse

from mirrorfit.io.camera import Camera
from mirrorfit.render.context import create_context
from mirrorfit.render.projection import gl_matrix_bytes, projection_from_K, view_from_Rt

Box = tuple[int, int, int, int]  # x, y, width, height in pixels (row 0 = top)

BOX_PAD_PX = 3  # margin around the projected vertices (anti-aliased edges)

PROJECT = """
uniform mat4 u_proj;      // camera -> clip (depth and w = z)
uniform vec4 u_fc;        // fx, fy, cx, cy
uniform float u_skew;
uniform vec4 u_box;       // the target's pixels: image box x, y, width, height
uniform float u_dist[5];  // k1 k2 p1 p2 k3
uniform bool u_distort;

vec4 project(vec3 cam) {
    float z = max(cam.z, 1e-6);  // behind the camera: the near plane clips it anyway
    vec2 n = cam.xy / z;
    if (u_distort) {
        float r2 = dot(n, n);
        float radial = 1.0 + r2 * (u_dist[0] + r2 * (u_dist[1] + r2 * u_dist[4]));
        n = n * radial + vec2(2.0 * u_dist[2] * n.x * n.y + u_dist[3] * (r2 + 2.0 * n.x * n.x),
                              u_dist[2] * (r2 + 2.0 * n.y * n.y) + 2.0 * u_dist[3] * n.x * n.y);
    }
    vec2 pix = vec2(u_fc.x * n.x + u_skew * n.y + u_fc.z, u_fc.y * n.y + u_fc.w);
    // OpenCV's pixel (0, 0) is the first pixel's centre, GL's its corner: hence +0.5.
    vec2 ndc = (pix - u_box.xy + 0.5) / u_box.zw * 2.0 - 1.0;
    vec4 clip = u_proj * vec4(cam, 1.0);  // depth as projection_from_K, w = z
    return vec4(ndc * clip.w, clip.z, clip.w);
}
"""

GARMENT_VERTEX = (
    """
#version 330
uniform mat4 u_view;  // world -> camera, the cloth's unit scale folded in
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
out vec3 v_cam;
out vec3 v_normal;
out vec2 v_uv;
"""
    + PROJECT
    + """
void main() {
    vec4 cam = u_view * vec4(in_pos, 1.0);
    v_cam = cam.xyz;
    v_normal = mat3(u_view) * in_normal;
    v_uv = in_uv;
    gl_Position = project(cam.xyz);
}
"""
)

GARMENT_FRAGMENT = """
#version 330
uniform vec3 u_rgb;
uniform bool u_textured;
uniform sampler2D u_texture;
uniform vec3 u_light_dir;   // towards the light, camera coordinates
uniform float u_ambient;
uniform float u_diffuse;
uniform float u_inner;      // the inside of the garment (seen through openings) is darker
in vec3 v_cam;
in vec3 v_normal;
in vec2 v_uv;
out vec4 f_color;

void main() {
    vec3 n = normalize(v_normal);
    vec3 to_eye = normalize(-v_cam);
    float side = 1.0;
    if (dot(n, to_eye) < 0.0) {  // the inner face: shade it with its own normal, darker
        n = -n;
        side = u_inner;
    }
    vec3 albedo = u_textured ? texture(u_texture, v_uv).rgb : u_rgb;
    float shade = u_ambient + u_diffuse * max(dot(n, u_light_dir), 0.0);
    f_color = vec4(clamp(albedo * shade * side, 0.0, 1.0), 1.0);  // resolve -> premultiplied
}
"""

BODY_DEPTH_VERTEX = (
    """
#version 330
uniform mat4 u_view;        // world -> camera, the pose's unit scale folded in
uniform sampler2D u_skin;   // (4 x J) RGBA32F: texel (i, j) = column i of influence j's matrix
uniform float u_push;       // camera units the body's depth is pushed back along its ray
in vec3 in_pos;
in ivec4 in_joints;
in vec4 in_weights;
"""
    + PROJECT
    + """
mat4 skin_matrix(int j) {
    return mat4(texelFetch(u_skin, ivec2(0, j), 0), texelFetch(u_skin, ivec2(1, j), 0),
                texelFetch(u_skin, ivec2(2, j), 0), texelFetch(u_skin, ivec2(3, j), 0));
}

void main() {
    mat4 m = in_weights.x * skin_matrix(in_joints.x) + in_weights.y * skin_matrix(in_joints.y)
           + in_weights.z * skin_matrix(in_joints.z) + in_weights.w * skin_matrix(in_joints.w);
    vec3 cam = (u_view * (m * vec4(in_pos, 1.0))).xyz;
    // Scaling along the ray keeps the pixel and moves the depth: cloth a few mm inside the
    // body (the solver allows that) still shows, a limb centimetres in front still hides it.
    if (cam.z > 1e-6) cam *= (cam.z + u_push) / cam.z;
    gl_Position = project(cam);
}
"""
)

BODY_DEPTH_FRAGMENT = """
#version 330
out vec4 f_color;
void main() {
    f_color = vec4(0.0);  // the clear colour: harmless even where a colour mask is ignored
}
"""


@dataclass
class GarmentLook:
    """How the garment is drawn: its colour or texture and a light from the camera's side."""

    rgb: tuple[float, float, float] = (0.8, 0.2, 0.2)
    texture: np.ndarray | None = None  # (h, w, 3) uint8 image over the garment's UVs, row 0 = top
    light_dir_cam: tuple[float, float, float] = (-0.35, -0.5, -1.0)  # up-left of the camera
    ambient: float = 0.35
    diffuse: float = 0.75
    inner: float = 0.7


class VertexNormals:
    """Area-weighted vertex normals of a fixed triangle mesh, one sparse product per frame."""

    def __init__(self, faces: np.ndarray, n_vertices: int):
        self.faces = np.asarray(faces, dtype=np.int64)
        rows = self.faces.reshape(-1)
        cols = np.repeat(np.arange(len(self.faces)), 3)
        ones = np.ones(rows.size, dtype=np.float32)
        self.incidence = sparse.csr_matrix((ones, (rows, cols)), shape=(n_vertices, len(faces)))

    def __call__(self, positions: np.ndarray) -> np.ndarray:
        p = np.asarray(positions, dtype=np.float32)
        a, b, c = p[self.faces[:, 0]], p[self.faces[:, 1]], p[self.faces[:, 2]]
        normals = self.incidence @ np.cross(b - a, c - a)
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        return normals / np.maximum(length, 1e-12)


def _scaled_view(camera: Camera, scale: float) -> np.ndarray:
    return view_from_Rt(camera.R, camera.t) @ np.diag([scale, scale, scale, 1.0])


class GarmentRenderer:
    """Owns a GL context (unless given one); renders one clip's garment frame by frame.

    faces (T, 3) and uvs (V, 2) of the garment's render mesh; garment_scale: camera world units
    per cloth unit. body: a mirrorfit.body.BodyModel (or None: nothing occludes the garment);
    body_scale: camera world units per pose unit; body_push: how far (camera units) its depth
    is pushed back.
    """

    def __init__(
        self,
        camera: Camera,
        faces: np.ndarray,
        uvs: np.ndarray,
        look: GarmentLook | None = None,
        samples: int = 4,
        near: float = 5.0,
        far: float = 1e5,
        garment_scale: float = 1.0,
        body=None,
        body_scale: float = 1.0,
        body_push: float = 0.0,
        ctx: moderngl.Context | None = None,
    ):
        look = look or GarmentLook()
        self._owns_ctx = ctx is None
        self.ctx = ctx if ctx is not None else create_context()
        ctx = self.ctx
        self.camera = camera
        self.size = camera.image_size
        self.samples = max(1, min(int(samples), ctx.max_samples))
        self.near = float(near)
        self.garment_scale = float(garment_scale)
        faces = np.ascontiguousarray(faces, dtype=np.int32)
        uvs = np.ascontiguousarray(uvs, dtype=np.float32)
        self.n_vertices = len(uvs)
        self.normals = VertexNormals(faces, self.n_vertices)
        proj = projection_from_K(camera.K, camera.image_size, near, far)

        self.garment_prog = ctx.program(
            vertex_shader=GARMENT_VERTEX, fragment_shader=GARMENT_FRAGMENT
        )
        self.programs = [self.garment_prog]
        self.garment_prog["u_view"].write(gl_matrix_bytes(_scaled_view(camera, garment_scale)))
        self.garment_prog["u_rgb"].value = tuple(float(c) for c in look.rgb)
        light = np.asarray(look.light_dir_cam, dtype=np.float64)
        self.garment_prog["u_light_dir"].value = tuple(
            float(c) for c in light / np.linalg.norm(light)
        )
        self.garment_prog["u_ambient"].value = float(look.ambient)
        self.garment_prog["u_diffuse"].value = float(look.diffuse)
        self.garment_prog["u_inner"].value = float(look.inner)
        self.texture = None
        self.garment_prog["u_textured"].value = look.texture is not None
        if look.texture is not None:
            image = np.ascontiguousarray(look.texture[::-1], dtype=np.uint8)  # GL: v = 0 at bottom
            self.texture = ctx.texture((image.shape[1], image.shape[0]), 3, image.tobytes())
            self.texture.build_mipmaps()
            self.texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            self.garment_prog["u_texture"].value = 1

        self.position_vbo = ctx.buffer(reserve=self.n_vertices * 24, dynamic=True)
        self.uv_vbo = ctx.buffer(uvs.tobytes())
        self.garment_ibo = ctx.buffer(faces.tobytes())
        self.garment_vao = ctx.vertex_array(
            self.garment_prog,
            [(self.position_vbo, "3f 3f", "in_pos", "in_normal"), (self.uv_vbo, "2f", "in_uv")],
            index_buffer=self.garment_ibo,
            index_element_size=4,
        )
        self.buffers = [self.position_vbo, self.uv_vbo, self.garment_ibo]
        self.vaos = [self.garment_vao]

        self.body = body
        if body is not None:
            self._init_body(body, camera, body_scale, body_push)

        for prog in self.programs:
            prog["u_proj"].write(gl_matrix_bytes(proj))
            prog["u_fc"].value = (camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2])
            prog["u_skew"].value = float(camera.K[0, 1])
            prog["u_dist"].value = tuple(float(c) for c in camera.dist)
            prog["u_distort"].value = bool(np.any(camera.dist))
        self.capacity = (0, 0)
        self.fbo = self.msaa_fbo = None

    def _targets(self, width: int, height: int) -> None:
        """Framebuffers of at least width x height (they grow in 64-pixel steps, never shrink).

        They hold the garment's box, not the frame: llvmpipe's MSAA cost follows the size of
        the target, so a frame-sized one costs several times more even when scissored.
        """
        if width <= self.capacity[0] and height <= self.capacity[1]:
            return
        self._release_targets()
        cap = tuple(
            int(min(-(-max(n, c) // 64) * 64, limit))
            for n, c, limit in zip((width, height), self.capacity, self.size, strict=True)
        )
        ctx = self.ctx
        self.fbo = ctx.framebuffer([ctx.renderbuffer(cap, 4)], ctx.depth_renderbuffer(cap))
        if self.samples > 1:
            self.msaa_fbo = ctx.framebuffer(
                [ctx.renderbuffer(cap, 4, samples=self.samples)],
                ctx.depth_renderbuffer(cap, samples=self.samples),
            )
        self.capacity = cap

    def _release_targets(self) -> None:
        for fbo in (self.fbo, self.msaa_fbo):
            if fbo is not None:
                for attachment in (*fbo.color_attachments, fbo.depth_attachment):
                    attachment.release()
                fbo.release()
        self.fbo = self.msaa_fbo = None

    def _init_body(self, body, camera: Camera, body_scale: float, body_push: float) -> None:
        ctx = self.ctx
        self.n_influences = int(body.n_influences)
        self.body_prog = ctx.program(
            vertex_shader=BODY_DEPTH_VERTEX, fragment_shader=BODY_DEPTH_FRAGMENT
        )
        self.programs.append(self.body_prog)
        self.body_prog["u_view"].write(gl_matrix_bytes(_scaled_view(camera, body_scale)))
        self.body_prog["u_push"].value = float(body_push)
        self.body_prog["u_skin"].value = 0
        record = np.dtype([("pos", np.float32, 3), ("joints", np.int32, 4), ("w", np.float32, 4)])
        data = np.empty(len(body.vertices), dtype=record)
        data["pos"] = body.vertices
        data["joints"] = body.skin_joints
        data["w"] = body.skin_weights
        self.body_vbo = ctx.buffer(data.tobytes())
        self.body_ibo = ctx.buffer(np.ascontiguousarray(body.faces, dtype=np.int32).tobytes())
        self.body_vao = ctx.vertex_array(
            self.body_prog,
            [(self.body_vbo, "3f 4i 4f", "in_pos", "in_joints", "in_weights")],
            index_buffer=self.body_ibo,
            index_element_size=4,
        )
        self.skin_tex = ctx.texture((4, self.n_influences), 4, dtype="f4")
        self.skin_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.buffers += [self.body_vbo, self.body_ibo]
        self.vaos.append(self.body_vao)

    def garment_box(self, positions: np.ndarray) -> Box | None:
        """Screen box holding the garment's projection (padded); None when it is out of view."""
        w, h = self.size
        pixels, depth = self.camera.project(np.asarray(positions) * self.garment_scale)
        if np.any(depth <= self.near):
            return (0, 0, w, h)  # part of it is at or behind the camera: no tight bound
        lo = np.floor(pixels.min(axis=0)) - BOX_PAD_PX
        hi = np.ceil(pixels.max(axis=0)) + BOX_PAD_PX + 1
        # Even corners, so the box covers whole 2 x 2 chroma blocks of a yuv420p frame.
        lo, hi = np.floor(lo / 2) * 2, np.ceil(hi / 2) * 2
        x0, y0 = int(max(lo[0], 0)), int(max(lo[1], 0))
        x1, y1 = int(min(hi[0], w - w % 2)), int(min(hi[1], h - h % 2))
        if x1 <= x0 or y1 <= y0:
            return None
        return (x0, y0, x1 - x0, y1 - y0)

    def render(
        self, positions: np.ndarray, skin_matrices: np.ndarray | None = None
    ) -> tuple[Box, np.ndarray] | None:
        """The garment's box and its premultiplied RGBA (h, w, 4) uint8; None when out of view.

        positions: (V, 3) garment vertices in cloth units; skin_matrices: (n_influences, 4, 4)
        world-from-bind matrices of the body (ignored without a body).
        """
        positions = np.asarray(positions, dtype=np.float32)
        box = self.garment_box(positions)
        if box is None:
            return None
        interleaved = np.empty((self.n_vertices, 6), dtype=np.float32)
        interleaved[:, :3] = positions
        interleaved[:, 3:] = self.normals(positions)
        self.position_vbo.write(interleaved.tobytes())
        ctx = self.ctx
        x, y, bw, bh = box
        self._targets(bw, bh)
        for prog in self.programs:
            prog["u_box"].value = (float(x), float(y), float(bw), float(bh))
        target = self.msaa_fbo if self.msaa_fbo is not None else self.fbo
        region = (0, 0, bw, bh)
        target.viewport = region
        target.scissor = region
        target.use()
        target.clear(0.0, 0.0, 0.0, 0.0, depth=1.0, viewport=region)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        if self.body is not None and skin_matrices is not None:
            mats = np.asarray(skin_matrices, dtype=np.float32).reshape(self.n_influences, 4, 4)
            self.skin_tex.write(np.ascontiguousarray(mats.transpose(0, 2, 1)).tobytes())
            self.skin_tex.use(0)
            target.color_mask = (False, False, False, False)
            target.use()  # moderngl applies the mask when the framebuffer is bound
            ctx.front_face = "cw"  # counter-clockwise from outside, mirrored by the y-down view
            ctx.enable(moderngl.CULL_FACE)
            self.body_vao.render(moderngl.TRIANGLES)
            ctx.disable(moderngl.CULL_FACE)
            target.color_mask = (True, True, True, True)
            target.use()
        if self.texture is not None:
            self.texture.use(1)
        self.garment_vao.render(moderngl.TRIANGLES)
        ctx.disable(moderngl.DEPTH_TEST)
        if self.msaa_fbo is not None:
            self.fbo.viewport = region
            self.fbo.scissor = region
            self.fbo.use()  # the resolve blit is scissored to the box
            ctx.copy_framebuffer(self.fbo, self.msaa_fbo)
        rgba = np.empty((bh, bw, 4), dtype=np.uint8)
        self.fbo.read_into(rgba, viewport=region, components=4, alignment=1)
        return box, rgba

    def release(self) -> None:
        """Free the GL resources (and the context, when the renderer made it)."""
        if self._owns_ctx:
            self.ctx.release()
            return
        self._release_targets()
        textures = [t for t in (self.texture, getattr(self, "skin_tex", None)) if t is not None]
        for obj in (*self.vaos, *self.buffers, *textures, *self.programs):
            obj.release()

    def __enter__(self) -> "GarmentRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.release()
