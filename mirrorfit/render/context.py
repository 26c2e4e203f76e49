"""The one place that creates moderngl contexts: headless EGL (works on llvmpipe without a GPU)."""

import moderngl

from mirrorfit.errors import MirrorfitError

GL_REQUIRE = 330


def create_context() -> moderngl.Context:
    """A standalone OpenGL 3.3+ context on EGL; a clear error when there is no EGL driver."""
    try:
        return moderngl.create_standalone_context(backend="egl", require=GL_REQUIRE)
    except Exception as exc:  # moderngl raises plain Exception for missing drivers
        raise MirrorfitError(
            f"cannot create a headless OpenGL {GL_REQUIRE // 100}.{GL_REQUIRE % 100 // 10} context"
            f" through EGL ({exc}); install Mesa's EGL and llvmpipe (make sysdeps)"
        ) from exc


def renderer_name(ctx: moderngl.Context) -> str:
    info = ctx.info
    return f"{info.get('GL_RENDERER', '?')} / {info.get('GL_VERSION', '?')}"
