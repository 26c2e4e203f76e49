"""`synth`: render a skinned body in a marker suit, driven by a BVH, through a fitted camera.

Writes into one folder (atomically): video.mp4 (H.264), masks/NNNNNN.png (exact, from the
same render), skin/NNNNNN.png (the bare skin seen), markers.npz (each suit square's visible
area and centroid per frame, mirrorfit/synth/truth.py), pose.bvh (the motion as rendered, one
frame per video frame), camera.json and meta.json. Frames are streamed: the GPU (or llvmpipe)
renders frame k while ffmpeg encodes earlier frames in its own process and a small thread pool
writes the mask PNGs and the marker rows.
"""

import json
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import imageio_ffmpeg
import moderngl
import numpy as np

import mirrorfit
from mirrorfit.body import build_body, guess_unit_cm, skinning_matrices
from mirrorfit.config import to_dict
from mirrorfit.errors import ConfigError, InputError
from mirrorfit.io.atomic import atomic_dir
from mirrorfit.io.bvh import read_bvh, write_bvh
from mirrorfit.io.camera import Camera, write_camera
from mirrorfit.io.masks import write_mask
from mirrorfit.io.video import VideoWriter
from mirrorfit.progress import Progress, no_progress
from mirrorfit.render import FrameLook, SuitRenderer, renderer_name
from mirrorfit.render.suit_renderer import SuitPattern
from mirrorfit.skeleton.cuts import find_cuts, split_at
from mirrorfit.skeleton.kinematics import end_site_positions, forward_kinematics
from mirrorfit.skeleton.model import POSITION_CHANNELS, Motion, Skeleton
from mirrorfit.skeleton.resample import resample
from mirrorfit.skeleton.roles import find_roles, require_roles
from mirrorfit.synth.background import Flicker, MovingObjects, make_scene
from mirrorfit.synth.camera_fit import facing_direction, fit_camera
from mirrorfit.synth.config import SynthConfig, parse_frames
from mirrorfit.synth.framing import frame_subject
from mirrorfit.synth.lens import make_lens
from mirrorfit.synth.lighting import LightSchedule, make_light
from mirrorfit.synth.root import remove_horizontal_drift, shift_root, translating_joint
from mirrorfit.synth.suit import make_suit_pattern, pattern_summary
from mirrorfit.synth.truth import MarkerTruthWriter

META_FORMAT = "mirrorfit.synth"
META_FORMAT_VERSION = 1
CHUNK_FRAMES = 32  # poses skinned per batch: memory stays flat whatever the clip length
MAX_PENDING = 3  # frames queued for ffmpeg / the mask writers before the renderer waits


@dataclass
class SynthResult:
    out: Path
    n_frames: int
    camera: Camera
    seconds: dict[str, float] = field(default_factory=dict)  # where the time went


def select_frames(motion: Motion, frames: str, source: str) -> tuple[Motion, int, int]:
    """The source frames A:B (B excluded, clipped to the clip's end)."""
    start, stop = parse_frames(frames)
    stop = motion.n_frames if stop is None else min(stop, motion.n_frames)
    if motion.n_frames == 0:
        raise InputError(source, "the BVH has no frames")
    if start >= stop:
        raise ConfigError(
            f"frames {frames!r} selects nothing: {source} has {motion.n_frames} frames"
        )
    return motion.slice(start, stop), start, stop


@dataclass
class SourcePiece:
    """A motion to render (already cut to the wanted source frames) and where it came from."""

    motion: Motion
    source: str = "<motion>"
    first_frame: int = 0  # its first frame's index in the source BVH


@dataclass
class Segment:
    """A stretch of the video rendered from one piece of a source without a cut."""

    source: str
    source_frames: tuple[int, int]  # in the source BVH (end excluded)
    frames: tuple[int, int]  # in the video (end excluded)

    def to_dict(self) -> dict:
        return {
            "source": self.source,
            "source_frames": list(self.source_frames),
            "frames": list(self.frames),
        }


def check_same_skeleton(first: Skeleton, other: Skeleton, source: str) -> None:
    """Joined motions share one skeleton: the same joints, parents and channels, and the same
    bone lengths where a joint has no position channels to carry its own."""
    if other.names != first.names or not np.array_equal(other.parents, first.parents):
        raise InputError(
            source, "its skeleton (joints or hierarchy) differs from the first motion's"
        )
    if other.channels != first.channels:
        raise InputError(source, "its channel layout differs from the first motion's")
    size = float(np.abs(first.offsets).sum(axis=1).max()) or 1.0
    fixed = [j for j, c in enumerate(first.channels) if not any(n in POSITION_CHANNELS for n in c)]
    if fixed and np.abs(other.offsets[fixed] - first.offsets[fixed]).max() > 0.01 * size:
        raise InputError(source, "its bone lengths differ from the first motion's")


def prepare_segment(motion: Motion, config: SynthConfig, hips: int) -> Motion:
    """Resampled to the video rate, with the horizontal drift removed for --root center."""
    motion = resample(motion, config.fps)
    if config.root == "center":
        motion = remove_horizontal_drift(motion, hips, config.root_smoothing_s)
    return motion


def join_pieces(
    pieces: list[SourcePiece], config: SynthConfig, hips: int, unit_cm: float
) -> tuple[Motion, list[Segment]]:
    """Split each piece at its cuts, prepare every part alone and join them in order."""
    skeleton = pieces[0].motion.skeleton
    parts, segments, done = [], [], 0
    for piece in pieces:
        check_same_skeleton(skeleton, piece.motion.skeleton, piece.source)
        cuts = find_cuts(piece.motion, hips, unit_cm, config.cuts) if config.split_cuts else []
        for a, b in split_at(piece.motion, np.asarray(cuts, dtype=np.int64)):
            part = prepare_segment(piece.motion.slice(a, b), config, hips)
            source_frames = (piece.first_frame + a, piece.first_frame + b)
            segments.append(Segment(piece.source, source_frames, (done, done + part.n_frames)))
            parts.append(part.values)
            done += part.n_frames
    return Motion(skeleton, np.concatenate(parts), 1.0 / config.fps), segments


def prepare_motion(motion: Motion, config: SynthConfig, hips: int) -> Motion:
    """One motion as synth renders it (cut, resampled, drift removed), before the framing."""
    unit_cm = guess_unit_cm(motion.skeleton)
    return join_pieces([SourcePiece(motion)], config, hips, unit_cm)[0]


# Directions whose extremes summarise a frame's surface for the camera fit (a 26-DOP).
_DOP = np.array(
    [
        (x, y, z)
        for x in (-1, 0, 1)
        for y in (-1, 0, 1)
        for z in (-1, 0, 1)
        if (x, y, z) != (0, 0, 0)
    ],
    dtype=np.float64,
)
VIEW_VERTICES = 1500  # body vertices skinned per frame to find its extremes


def surface_extremes(motion: Motion, body, chunk: int = 64) -> np.ndarray:
    """(F, 26, 3): per frame, the skinned body's extremes in 26 directions (from a subset of
    its vertices)."""
    stride = max(1, len(body.vertices) // VIEW_VERTICES)
    verts = np.asarray(body.vertices[::stride], dtype=np.float64)
    joints = body.skin_joints[::stride]
    weights = np.asarray(body.skin_weights[::stride], dtype=np.float64)
    out = np.empty((motion.n_frames, len(_DOP), 3))
    for start in range(0, motion.n_frames, chunk):
        values = motion.values[start : start + chunk]
        pos, rot = forward_kinematics(motion.skeleton, values)
        mats = skinning_matrices(body, pos, rot).astype(np.float64)
        skinned = np.zeros((len(values), len(verts), 3))
        for k in range(joints.shape[1]):
            m = mats[:, joints[:, k]]  # (f, n, 4, 4)
            moved = np.einsum("fnab,nb->fna", m[..., :3, :3], verts) + m[..., :3, 3]
            skinned += weights[None, :, k, None] * moved
        extreme = np.argmax(skinned @ _DOP.T, axis=1)  # (f, 26)
        out[start : start + len(values)] = np.take_along_axis(skinned, extreme[..., None], axis=1)
    return out


def view_points(motion: Motion, body) -> np.ndarray:
    """(N, 3) points the camera must keep in view: per frame, the skinned body's extremes in 26
    directions plus its joints and end sites."""
    hull = surface_extremes(motion, body)
    pos, rot = forward_kinematics(motion.skeleton, motion.values)
    ends = [e[:, None] for e in end_site_positions(motion.skeleton, pos, rot).values()]
    return np.concatenate([hull, pos, *ends], axis=1).reshape(-1, 3)


def _versions(ctx_name: str) -> dict:
    return {
        "mirrorfit": mirrorfit.__version__,
        "numpy": np.__version__,
        "moderngl": moderngl.__version__,
        "ffmpeg": imageio_ffmpeg.get_ffmpeg_version(),
        "gl_renderer": ctx_name,
    }


@dataclass
class Clip:
    """Everything fixed for one clip before its frames are rendered."""

    motion: Motion  # as rendered: resampled, drift removed and framed for --root center
    source_fps: float
    unit_cm: float
    body: object  # mirrorfit.body.BodyModel
    camera: Camera
    pattern: SuitPattern
    backdrop: np.ndarray
    light: LightSchedule
    objects: MovingObjects | None
    flicker: Flicker
    noise_seed: int
    segments: list[Segment] = field(default_factory=list)
    planned_share: np.ndarray | None = None  # (F,) the framing's planned height share


def plan_clip(pieces: Motion | list[SourcePiece], config: SynthConfig) -> Clip:
    """Join and prepare the motions, fit the camera and make every per-clip random choice
    (seeded by config.seed). Renders nothing."""
    if isinstance(pieces, Motion):
        pieces = [SourcePiece(pieces)]
    skeleton = pieces[0].motion.skeleton
    roles = find_roles(skeleton, config.body.roles)
    require_roles(roles, ("hips",), "synth")
    source_fps = pieces[0].motion.fps
    unit_cm = guess_unit_cm(skeleton)
    motion, segments = join_pieces(pieces, config, roles["hips"], unit_cm)

    seeds = np.random.SeedSequence(config.seed)
    rng_suit, rng_camera, rng_light, rng_room, rng_objects, rng_flicker = (
        np.random.default_rng(s) for s in seeds.spawn(6)
    )
    body = build_body(skeleton, config.body, reference_values=motion.values[0], unit_cm=unit_cm)
    first_pos, _ = forward_kinematics(skeleton, motion.values[:1])
    forward = facing_direction(first_pos[0], roles)
    planned = None
    # The framing moves the root: a skeleton without position channels keeps the fitted camera.
    if config.root == "center" and translating_joint(motion, roles["hips"]) is not None:
        framing = frame_subject(
            surface_extremes(motion, body),
            [s.frames for s in segments],
            forward,
            config.camera,
            config.size,
            unit_cm,
            config.fps,
            config.root_smoothing_s,
            rng_camera,
        )
        motion = shift_root(motion, roles["hips"], framing.shift)
        camera, planned = framing.camera, framing.predicted_share
        first_pos, _ = forward_kinematics(skeleton, motion.values[:1])
    else:
        camera = fit_camera(
            view_points(motion, body), forward, config.camera, config.size, unit_cm, rng_camera
        )
    camera.dist = np.array([*config.distortion, 0.0, 0.0, 0.0])
    light = make_light(camera.center - first_pos[0, roles["hips"]], config.light, rng_light)
    pattern = make_suit_pattern(
        body.corner_uv_cm, body.face_chart, body.n_charts, config.suit, rng_suit
    )
    backdrop, objects, flicker = make_scene(
        config.size, config.background, config.scene, pattern.palette_rgb,
        rng_room, rng_objects, rng_flicker,
    )  # fmt: skip
    return Clip(
        motion=motion,
        source_fps=source_fps,
        unit_cm=unit_cm,
        body=body,
        camera=camera,
        pattern=pattern,
        backdrop=backdrop,
        light=light,
        objects=objects,
        flicker=flicker,
        noise_seed=int(seeds.generate_state(1)[0]),
        segments=segments,
        planned_share=planned,
    )


def frame_look(clip: Clip, config: SynthConfig, index: int) -> FrameLook:
    time_s = index / config.fps
    light_dir, intensity, ambient = clip.light.at(time_s)
    return FrameLook(
        light_dir=light_dir,
        light=intensity,
        ambient=ambient,
        gain=clip.flicker.gain(index, config.fps),
        noise=config.noise,
        frame_index=index,
        objects=None if clip.objects is None else clip.objects.at(time_s),
    )


def render_frames(
    clip: Clip, folder: Path, config: SynthConfig, progress: Progress, seconds: dict
) -> str:
    """video.mp4, masks/, skin/ and markers.npz into `folder`; returns the GL renderer's name."""
    motion, body = clip.motion, clip.body
    per_m = 100.0 / clip.unit_cm
    masks_dir = folder / "masks"
    masks_dir.mkdir()
    skin_dir = folder / "skin"
    skin_dir.mkdir()
    n_frames = motion.n_frames
    markers = MarkerTruthWriter(folder / ".markers_scratch", n_frames, clip.pattern.cells)
    lens = make_lens(clip.camera)  # None for a pinhole; else render padded, remap per frame
    renderer = SuitRenderer(
        body,
        clip.camera if lens is None else lens.render_camera,
        clip.pattern,
        clip.backdrop if lens is None else lens.pad_image(clip.backdrop),
        config.body.skin_rgb,
        samples=config.samples,
        seed=clip.noise_seed,
        near=config.camera.near_m * per_m,
        far=config.camera.far_m * per_m,
    )
    gl_name = renderer_name(renderer.ctx)
    t_render = 0.0
    pending: deque[Future] = deque()

    def save_truth(index: int, rgba: np.ndarray, ids: np.ndarray) -> None:
        write_mask(masks_dir, index, renderer.mask_from_coverage(rgba))
        write_mask(skin_dir, index, renderer.skin_mask(ids))
        markers.put(index, *renderer.square_stats(ids))

    def save_frame(rgba: np.ndarray) -> None:
        video.write(renderer.rgb_of(rgba))

    video = VideoWriter(folder / "video.mp4", config.fps, config.size, config.crf, config.preset)
    with (
        renderer,
        video,
        ThreadPoolExecutor(1, thread_name_prefix="video") as video_pool,
        ThreadPoolExecutor(config.mask_threads, thread_name_prefix="masks") as mask_pool,
    ):
        for start in range(0, n_frames, CHUNK_FRAMES):
            values = motion.values[start : start + CHUNK_FRAMES]
            world_pos, world_rot = forward_kinematics(motion.skeleton, values)
            matrices = skinning_matrices(body, world_pos, world_rot)
            for k in range(len(values)):
                index = start + k
                look = frame_look(clip, config, index)
                t0 = time.perf_counter()
                rgba, ids = renderer.render_with_ids(matrices[k], look)
                if lens is not None:  # RGB, body coverage and truth ids through the lens
                    rgba, ids = lens.remap(rgba), lens.remap_labels(ids)
                t_render += time.perf_counter() - t0
                pending.append(video_pool.submit(save_frame, rgba))
                pending.append(mask_pool.submit(save_truth, index, rgba, ids))
                while len(pending) > 2 * MAX_PENDING:
                    pending.popleft().result()  # a writer's error is raised here
                progress(index + 1, n_frames, "synth")
        while pending:
            pending.popleft().result()
        t_close = time.perf_counter()
    seconds["render"] = t_render
    seconds["encode_tail"] = time.perf_counter() - t_close
    t0 = time.perf_counter()
    markers.write(folder / "markers.npz", config.size, to_dict(config))
    seconds["markers"] = time.perf_counter() - t0
    return gl_name


def clip_meta(clip: Clip, config: SynthConfig, pieces: list[SourcePiece], gl_name: str) -> dict:
    skeleton = clip.motion.skeleton
    body = clip.body
    first = pieces[0]
    share = clip.planned_share
    return {
        "format": META_FORMAT,
        "format_version": META_FORMAT_VERSION,
        "versions": _versions(gl_name),
        "seed": config.seed,
        "config": to_dict(config),
        "source_motion": first.source,  # the first motion; `segments` lists them all
        "source_frames": [first.first_frame, first.first_frame + first.motion.n_frames],
        "source_motions": [p.source for p in pieces],
        "segments": [s.to_dict() for s in clip.segments],
        "source_fps": clip.source_fps,
        "fps": config.fps,
        "n_frames": clip.motion.n_frames,
        "size": list(config.size),
        "background": config.background,
        "root": config.root,
        "planned_height_share": None
        if share is None
        else {
            "min": float(share.min()),
            "median": float(np.median(share)),
            "max": float(share.max()),
        },
        "unit_cm": clip.unit_cm,
        "noise_seed": clip.noise_seed,
        "light": clip.light.to_dict(),
        "flicker": clip.flicker.to_dict(),
        "objects": None if clip.objects is None else clip.objects.to_dict(),
        "body": {
            "n_vertices": int(len(body.vertices)),
            "n_faces": int(len(body.faces)),
            "n_charts": int(body.n_charts),
            "roles": {role: skeleton.names[j] for role, j in sorted(body.roles.items())},
        },
        "suit": pattern_summary(clip.pattern),
    }


def synthesize(
    pieces: Motion | list[SourcePiece],
    out: str | Path,
    config: SynthConfig | None = None,
    progress: Progress = no_progress,
) -> SynthResult:
    """Render the motions (each already cut to its wanted source frames) one after another
    into the folder `out`."""
    config = config or SynthConfig()
    config.validate()
    if isinstance(pieces, Motion):
        pieces = [SourcePiece(pieces)]
    seconds: dict[str, float] = {}
    t_start = time.perf_counter()
    with atomic_dir(out) as tmp:  # fails at once on an unwritable output
        clip = plan_clip(pieces, config)
        seconds["setup"] = time.perf_counter() - t_start
        gl_name = render_frames(clip, tmp, config, progress, seconds)
        write_bvh(tmp / "pose.bvh", clip.motion)
        write_camera(tmp / "camera.json", clip.camera)
        meta = clip_meta(clip, config, pieces, gl_name)
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    seconds["total"] = time.perf_counter() - t_start
    return SynthResult(Path(out), clip.motion.n_frames, clip.camera, seconds)


def read_pieces(motion_paths, config: SynthConfig) -> list[SourcePiece]:
    """Each BVH with `config.frames` (source frames A:B of every file) selected."""
    if isinstance(motion_paths, (str, Path)):
        motion_paths = [motion_paths]
    if not motion_paths:
        raise ConfigError("synth needs at least one --motion")
    pieces = []
    for path in motion_paths:
        motion, start, _ = select_frames(read_bvh(path), config.frames, str(path))
        if pieces:
            check_same_skeleton(pieces[0].motion.skeleton, motion.skeleton, str(path))
        pieces.append(SourcePiece(motion, str(path), start))
    return pieces


def run(
    motion_paths: str | Path | list[str | Path],
    out: str | Path,
    config: SynthConfig | None = None,
    progress: Progress = no_progress,
) -> SynthResult:
    """Read the BVHs, select `config.frames` of each, and render them one after another (each
    split at its cuts) as one clip into the folder `out`."""
    config = config or SynthConfig()
    config.validate()
    return synthesize(read_pieces(motion_paths, config), out, config, progress)
