"""GLSL sources: the skinned suit body, the scene behind it and moving objects.

Every shader that writes a pixel adds the same sensor noise (a hash of pixel, frame and seed)
and the global flicker gain, so no separate post pass is needed: a multisample resolve (or
nothing, without MSAA) gives the final image. Alpha is body coverage: 1 from the body, 0 from
everything else (objects blend colour only), so the resolved alpha is the share of a pixel's
samples that the body covers.

A second, integer target gets each pixel's surface id (the truth for markers.npz and skin/),
from the same fragments and depth test as the colour, so it is exactly what is seen:
0 not body, 1 bare skin, 2 suit ground, 3 + k suit square k (k = row * columns + column of the
suit's cell table) where the pixel centre lies inside the square.
"""

ID_NONE, ID_SKIN, ID_GROUND, ID_FIRST_SQUARE = 0, 1, 2, 3

# Shared by all fragment shaders: `sensor(colour)` applies gain and noise.
SENSOR = """
uniform float u_gain;    // global light flicker
uniform float u_noise;   // standard deviation in 8-bit levels
uniform uint u_seed;
uniform uint u_frame;

uvec3 pcg3d(uvec3 v) {  // Jarzynski & Olano 2020
    v = v * 1664525u + 1013904223u;
    v.x += v.y * v.z; v.y += v.z * v.x; v.z += v.x * v.y;
    v ^= v >> 16u;
    v.x += v.y * v.z; v.y += v.z * v.x; v.z += v.x * v.y;
    return v;
}

vec3 sensor(vec3 colour) {
    uvec3 h = pcg3d(uvec3(uvec2(gl_FragCoord.xy), (u_frame * 747796405u) ^ u_seed));
    // Two 16-bit uniforms per channel: triangular, roughly Gaussian, unit variance.
    vec3 noise = ((vec3(h & 0xffffu) + vec3(h >> 16u)) / 65535.0 - 1.0) * 2.449490;
    return colour * u_gain + noise * (u_noise / 255.0);
}
"""

BODY_VERTEX = """
#version 330
uniform mat4 u_mvp;
uniform sampler2D u_skin;  // (4 x J) RGBA32F: texel (i, j) = column i of joint j's skinning matrix
in vec3 in_pos;
in vec3 in_normal;
in ivec4 in_joints;
in vec4 in_weights;
in vec2 in_uv;
in int in_chart;
in ivec2 in_cell_base;
out vec3 v_normal;
out vec2 v_uv;
flat out int v_chart;
flat out ivec2 v_cell_base;

mat4 skin_matrix(int j) {
    return mat4(texelFetch(u_skin, ivec2(0, j), 0), texelFetch(u_skin, ivec2(1, j), 0),
                texelFetch(u_skin, ivec2(2, j), 0), texelFetch(u_skin, ivec2(3, j), 0));
}

void main() {
    mat4 m = in_weights.x * skin_matrix(in_joints.x) + in_weights.y * skin_matrix(in_joints.y)
           + in_weights.z * skin_matrix(in_joints.z) + in_weights.w * skin_matrix(in_joints.w);
    v_normal = mat3(m) * in_normal;
    v_uv = in_uv;
    v_chart = in_chart;
    v_cell_base = in_cell_base;
    gl_Position = u_mvp * (m * vec4(in_pos, 1.0));
}
"""

BODY_FRAGMENT = (
    """
#version 330
uniform usampler2D u_layout;  // marker colour index per suit cell
uniform vec3 u_palette[4];    // ground, then the three marker colours
uniform vec3 u_skin_rgb;
uniform vec3 u_light_dir;     // towards the light, world
uniform float u_light;
uniform float u_ambient;
uniform float u_pitch;        // cm: square + gap
uniform float u_square;       // cm
uniform float u_max_filter;   // cm: bound on the anti-aliasing width at grazing angles
in vec3 v_normal;
in vec2 v_uv;
flat in int v_chart;
flat in ivec2 v_cell_base;
layout(location = 0) out vec4 f_color;
layout(location = 1) out uint f_id;
"""
    + SENSOR
    + """
void main() {
    vec3 n = normalize(v_normal);
    float shade = u_ambient + u_light * max(dot(n, u_light_dir), 0.0);
    vec3 albedo = u_skin_rgb;
    f_id = 1u;
    if (v_chart >= 0) {
        vec2 cell = floor(v_uv / u_pitch);
        vec2 local = v_uv - cell * u_pitch;
        float lo = 0.5 * (u_pitch - u_square);
        vec2 inside = min(local - lo, lo + u_square - local);  // cm inside the square, < 0 outside
        // Box-filtered edge: uv is linear over the face, so fwidth never straddles a chart seam.
        vec2 width = clamp(fwidth(v_uv), vec2(1e-3), vec2(u_max_filter));
        vec2 cover = clamp(inside / width + 0.5, 0.0, 1.0);
        ivec2 texel = clamp(ivec2(cell) + v_cell_base, ivec2(0), textureSize(u_layout, 0) - 1);
        uint colour = texelFetch(u_layout, texel, 0).r;
        albedo = mix(u_palette[0], u_palette[1 + int(colour)], cover.x * cover.y);
        ivec2 table = textureSize(u_layout, 0);
        bool on_square = all(greaterThanEqual(inside, vec2(0.0)));  // the pixel centre
        f_id = on_square ? 3u + uint(texel.y * table.x + texel.x) : 2u;
    }
    f_color = vec4(sensor(albedo * shade), 1.0);
}
"""
)

FULLSCREEN_VERTEX = """
#version 330
void main() {
    // One triangle covering the viewport at the far plane, no vertex buffer needed.
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 1.0, 1.0);
}
"""

SCENE_FRAGMENT = (
    """
#version 330
uniform sampler2D u_scene;  // full-size backdrop, row 0 = top (framebuffer rows are image rows)
layout(location = 0) out vec4 f_color;
layout(location = 1) out uint f_id;
"""
    + SENSOR
    + """
void main() {
    f_color = vec4(sensor(texelFetch(u_scene, ivec2(gl_FragCoord.xy), 0).rgb), 0.0);
    f_id = 0u;
}
"""
)

# Moving objects: one instanced quad each over its bounding box, at the far plane, so the depth
# test keeps them behind the body; blended over the scene for anti-aliased edges.
OBJECT_VERTEX = """
#version 330
uniform vec2 u_size;
in vec4 in_geom;    // centre x, centre y, half width, half height (pixels)
in vec4 in_color;   // rgb, shape: 0 disc, 1 box, 2 box with suit squares
in vec4 in_extra;   // pattern colour rgb, pattern pitch (pixels)
out vec2 v_pix;
flat out vec4 v_geom;
flat out vec4 v_color;
flat out vec4 v_extra;

void main() {
    const vec2 corners[6] = vec2[](vec2(-1, -1), vec2(1, -1), vec2(1, 1),
                                   vec2(-1, -1), vec2(1, 1), vec2(-1, 1));
    vec2 pix = in_geom.xy + corners[gl_VertexID] * (in_geom.zw + 2.0);
    v_pix = pix;
    v_geom = in_geom;
    v_color = in_color;
    v_extra = in_extra;
    gl_Position = vec4(pix / u_size * 2.0 - 1.0, 1.0, 1.0);
}
"""

OBJECT_FRAGMENT = (
    """
#version 330
in vec2 v_pix;
flat in vec4 v_geom;
flat in vec4 v_color;
flat in vec4 v_extra;
layout(location = 0) out vec4 f_color;
layout(location = 1) out uint f_id;
"""
    + SENSOR
    + """
void main() {
    vec2 d = (v_pix - v_geom.xy) / v_geom.zw;
    float shape = v_color.w;
    float dist = shape < 0.5 ? length(d) : max(abs(d.x), abs(d.y));
    float alpha = clamp((1.0 - dist) / max(fwidth(dist), 1e-4) + 0.5, 0.0, 1.0);
    if (alpha <= 0.0) discard;
    vec3 c = v_color.rgb * (1.05 - 0.12 * dot(d, d));  // a little relief
    if (shape > 1.5) {
        vec2 q = fract((v_pix - v_geom.xy) / v_extra.w);
        if (all(greaterThan(q, vec2(0.2))) && all(lessThan(q, vec2(0.8)))) {
            c = v_extra.rgb;
        }
    }
    f_color = vec4(sensor(c), alpha);  // blended into colour only: alpha stays 0 (not body)
    f_id = 0u;  // integer targets are never blended
}
"""
)
