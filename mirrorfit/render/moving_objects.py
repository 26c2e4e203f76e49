"""The room's moving objects: one instanced quad each, blended over the frame after the scene.

Both the suit and the board renderer draw the same objects (synth/background.make_scene), so
the buffer, the upload and the blend state live here once.
"""

import moderngl
import numpy as np

from mirrorfit.render import shaders

OBJECT_FIELDS = 12  # per moving object: geom (4), colour + shape (4), pattern colour + pitch (4)


class MovingObjects:
    """Instanced object quads with their own program (shaders.OBJECT_VERTEX / OBJECT_FRAGMENT);
    the owner sets the look uniforms it shares with its other programs on `program`."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int]):
        self.ctx = ctx
        self.program = ctx.program(
            vertex_shader=shaders.OBJECT_VERTEX, fragment_shader=shaders.OBJECT_FRAGMENT
        )
        self.vbo = ctx.buffer(reserve=4 * OBJECT_FIELDS * 64, dynamic=True)
        self.vao = ctx.vertex_array(
            self.program, [(self.vbo, "4f 4f 4f/i", "in_geom", "in_color", "in_extra")]
        )
        self.program["u_size"].value = (float(size[0]), float(size[1]))

    def upload(self, objects: np.ndarray | None) -> int:
        """Writes this frame's (N, OBJECT_FIELDS) objects; returns N."""
        if objects is None or len(objects) == 0:
            return 0
        block = np.ascontiguousarray(objects, dtype=np.float32).reshape(-1, OBJECT_FIELDS)
        if block.nbytes > self.vbo.size:
            self.vbo.orphan(block.nbytes)
        self.vbo.write(block.tobytes())
        return len(block)

    def draw(self, n_objects: int) -> None:
        """Blends the first `n_objects` over the bound framebuffer; colour blends by the
        object's edge coverage, alpha (the subject's coverage) is kept."""
        if not n_objects:
            return
        ctx = self.ctx
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = (
            moderngl.SRC_ALPHA,
            moderngl.ONE_MINUS_SRC_ALPHA,
            moderngl.ZERO,
            moderngl.ONE,
        )
        self.vao.render(moderngl.TRIANGLES, vertices=6, instances=n_objects)
        ctx.disable(moderngl.BLEND)

    def release(self) -> None:
        self.vao.release()
        self.vbo.release()
        self.program.release()
