"""`composite`: render the simulated garment from the camera and blend it into the video.

Per frame: the garment (cloth.npz) is drawn lit, multisampled, with the body posed by --pose in
the depth buffer only (limbs in front hide it), inside its screen box; that box is read back
and blended over the decoded frame; the frame goes to ffmpeg. Decoding runs in a thread
(ffmpeg's own process behind it), encoding in another (x264 in ffmpeg's process), so the
main thread only renders and blends. `--debug-out` writes a second video: the input frame
with the mask's outline, the detected markers and the reprojected skeleton.

Every input is checked before anything is written: frame counts of video, cloth and pose,
the camera's image size, the files' formats. Outputs are written atomically (VideoWriter).

Frames stay yuv420p from decoder to encoder (the layer is converted for its box only): two
full-frame colour conversions fewer, and half the bytes through the pipes.
"""

import contextlib
import resource
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from mirrorfit.composite.blend import over_i420
from mirrorfit.composite.config import CompositeConfig
from mirrorfit.composite.overlay import draw_markers, draw_mask_outline, draw_skeleton
from mirrorfit.errors import InputError
from mirrorfit.io.bvh import read_bvh
from mirrorfit.io.camera import Camera, read_camera
from mirrorfit.io.cloth import read_cloth
from mirrorfit.io.features import FeatureSet, read_features
from mirrorfit.io.masks import mask_indices, mask_name, read_mask
from mirrorfit.io.video import VideoInfo, VideoWriter, probe_video, read_frames
from mirrorfit.progress import Progress, no_progress
from mirrorfit.read_ahead import ReadAhead
from mirrorfit.skeleton.model import Motion

CHUNK_FRAMES = 32  # poses skinned per batch: memory stays flat whatever the clip length
RATE_TOLERANCE = 0.01  # relative frame-rate difference accepted between video, cloth and pose


@dataclass
class CompositeReport:
    out: Path
    n_frames: int
    size: tuple[int, int]
    fps: float
    garment_frames: int  # frames in which some garment was drawn
    mesh: str  # the garment mesh drawn: render or proxy
    seconds: dict[str, float] = field(default_factory=dict)  # where the time went

    @property
    def frames_per_second(self) -> float:
        return self.n_frames / max(self.seconds.get("frames", 0.0), 1e-9)


def read_marker_features(path: str | Path, n_frames: int) -> FeatureSet:
    """The features.npz whose markers the debug video draws, checked against the video."""
    features = read_features(path)
    if features.n_frames != n_frames:
        raise InputError(path, f"has {features.n_frames} frames, the video {n_frames}")
    return features


@dataclass
class Inputs:
    """Everything read and checked before the first frame is written."""

    video: Path
    info: VideoInfo
    fps: float
    camera: Camera
    cloth: dict
    garment_scale: float  # camera world units per cloth unit
    motion: Motion | None
    body: object | None  # mirrorfit.body.BodyModel
    body_scale: float  # camera world units per pose unit
    masks: Path | None
    mask_frames: set[int]
    markers: FeatureSet | None  # features.npz, for the detected markers
    texture: np.ndarray | None
    rgb: tuple[float, float, float]
    mesh: "GarmentMesh | None" = None


def _check_rate(path, what: str, fps: float, video_fps: float | None) -> None:
    if video_fps and abs(fps - video_fps) > RATE_TOLERANCE * video_fps:
        raise InputError(
            path, f"{what} runs at {fps:g} frames/s, the video at {video_fps:g} (no resampling)"
        )


def garment_look(cloth_config: dict, config: CompositeConfig) -> tuple[tuple, str]:
    """The garment's colour and texture file: its own config's `rgb` / `texture` if it has them
    (a garment TOML may carry them), else composite's for its kind."""
    garment = cloth_config.get("garment", {}) if isinstance(cloth_config, dict) else {}
    kind = garment.get("kind", "tshirt")
    rgb = config.look.dress_rgb if kind == "dress" else config.look.tshirt_rgb
    rgb = tuple(float(c) for c in garment.get("rgb", rgb))
    return rgb, str(garment.get("texture", "") or config.look.texture)


def read_texture(path: str) -> np.ndarray:
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(path, "not a readable texture image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def open_inputs(
    video, cloth_path, camera_path, pose, masks, features, config: CompositeConfig
) -> Inputs:
    from mirrorfit.body import build_body, guess_unit_cm

    camera = read_camera(camera_path)
    cloth = read_cloth(cloth_path)
    info = probe_video(video)
    if info.size[0] % 2 or info.size[1] % 2:
        raise InputError(video, f"H.264 yuv420p needs an even frame size, got {info.size}")
    if tuple(camera.image_size) != info.size:
        raise InputError(
            camera_path,
            f"camera image size {camera.image_size[0]}x{camera.image_size[1]} differs from the"
            f" video's {info.size[0]}x{info.size[1]}",
        )
    n_cloth = len(cloth["positions"])
    if n_cloth != info.n_frames:
        raise InputError(
            cloth_path,
            f"has {n_cloth} frames, the video {info.n_frames} (no resampling: simulate the pose"
            " of this video)",
        )
    cloth_fps = 1.0 / float(cloth["frame_time"])
    _check_rate(cloth_path, "the cloth", cloth_fps, info.fps)
    faces, uvs = cloth["faces"], cloth["uvs"]
    n_vertices = len(cloth["rest_vertices"])
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.min() < 0 or faces.max() >= n_vertices:
        raise InputError(cloth_path, "faces do not index the garment's vertices")
    if uvs.shape != (n_vertices, 2):
        raise InputError(cloth_path, f"uvs have shape {uvs.shape}, expected ({n_vertices}, 2)")
    cloth_unit_m = float(cloth.get("world_unit_m", camera.world_unit_m))

    motion = body = None
    body_scale = 1.0
    if pose is not None:
        motion = read_bvh(pose)
        if motion.n_frames != info.n_frames:
            raise InputError(pose, f"has {motion.n_frames} frames, the video {info.n_frames}")
        _check_rate(pose, "the pose", motion.fps, info.fps)
        unit_cm = guess_unit_cm(motion.skeleton)
        body = build_body(motion.skeleton, config.body, motion.values[0], unit_cm)
        body_scale = unit_cm / 100.0 / camera.world_unit_m

    mask_frames: set[int] = set()
    if masks is not None:
        mask_frames = set(mask_indices(masks))
        if not mask_frames:
            raise InputError(masks, "no masks (NNNNNN.png) in this folder")
    markers = None if features is None else read_marker_features(features, info.n_frames)
    rgb, texture_path = garment_look(cloth["config"], config)
    texture = read_texture(texture_path) if texture_path else None
    inputs = Inputs(
        video=Path(video),
        info=info,
        fps=info.fps or cloth_fps,
        camera=camera,
        cloth=cloth,
        garment_scale=cloth_unit_m / camera.world_unit_m,
        motion=motion,
        body=body,
        body_scale=body_scale,
        masks=None if masks is None else Path(masks),
        mask_frames=mask_frames,
        markers=markers,
        texture=texture,
        rgb=rgb,
    )
    inputs.mesh = choose_mesh(inputs, config, cloth_path)
    return inputs


@dataclass
class GarmentMesh:
    """The mesh composite draws: the render mesh or the simulated proxy (see config.mesh)."""

    name: str
    faces: np.ndarray
    uvs: np.ndarray
    positions: np.ndarray  # (F, V, 3) cloth units


def median_edge_px(camera: Camera, positions: np.ndarray, faces: np.ndarray, scale: float):
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    pixels, _ = camera.project(np.asarray(positions, np.float64) * scale)
    return float(np.median(np.linalg.norm(pixels[edges[:, 0]] - pixels[edges[:, 1]], axis=1)))


def choose_mesh(inputs: "Inputs", config: CompositeConfig, cloth_path) -> GarmentMesh:
    cloth = inputs.cloth
    render = GarmentMesh("render", cloth["faces"], cloth["uvs"], cloth["positions"])
    has_proxy = "proxy_faces" in cloth and "proxy_positions" in cloth
    if config.mesh == "render" or (
        config.mesh == "auto" and (not has_proxy or inputs.texture is not None)
    ):
        return render
    if not has_proxy:
        raise InputError(cloth_path, "holds no proxy mesh (composite.mesh = proxy)")
    faces, positions = cloth["proxy_faces"].astype(np.int32), cloth["proxy_positions"]
    if positions.shape[0] != len(cloth["positions"]) or faces.max() >= positions.shape[1]:
        raise InputError(cloth_path, "proxy_positions and proxy_faces disagree with the cloth")
    proxy = GarmentMesh("proxy", faces, np.zeros((positions.shape[1], 2), np.float32), positions)
    if config.mesh == "proxy":
        return proxy
    middle = positions[len(positions) // 2]
    edge = median_edge_px(inputs.camera, middle, faces, inputs.garment_scale)
    return proxy if edge < config.proxy_below_px else render


class PoseStream:
    """Per frame: the body's skinning matrices and the joints' world positions, in chunks."""

    def __init__(self, motion: Motion, body):
        self.motion, self.body = motion, body
        self._start = -1
        self._mats = self._joints = None

    def at(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        from mirrorfit.body import skinning_matrices
        from mirrorfit.skeleton.kinematics import forward_kinematics

        start = index - index % CHUNK_FRAMES
        if start != self._start:
            values = self.motion.values[start : start + CHUNK_FRAMES]
            pos, rot = forward_kinematics(self.motion.skeleton, values)
            self._mats = skinning_matrices(self.body, pos, rot)
            self._joints = pos
            self._start = start
        return self._mats[index - start], self._joints[index - start]


def debug_frame(
    frame: np.ndarray, inputs: Inputs, index: int, joints: np.ndarray | None
) -> np.ndarray:
    """The input frame with the mask's outline, detected markers and the skeleton drawn over."""
    image = cv2.cvtColor(frame, cv2.COLOR_YUV2RGB_I420)
    if index in inputs.mask_frames:
        mask = read_mask(inputs.masks / mask_name(index))
        if mask.shape != image.shape[:2]:
            raise InputError(inputs.masks / mask_name(index), "mask size differs from the video's")
        draw_mask_outline(image, mask)
    if inputs.markers is not None:
        draw_markers(image, *inputs.markers.markers(index)[:2])
    if joints is not None:
        pixels, depth = inputs.camera.project(joints * inputs.body_scale)
        draw_skeleton(image, pixels, inputs.motion.skeleton.parents, depth > 0)
    return image


def _cpu_seconds() -> tuple[float, float]:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


def composite_frames(
    inputs: Inputs,
    out: Path,
    debug_out: Path | None,
    config: CompositeConfig,
    progress: Progress,
    seconds: dict,
) -> int:
    """Stream every frame through render -> blend -> encode; returns frames with garment."""
    from mirrorfit.render.garment_renderer import GarmentLook, GarmentRenderer

    camera = inputs.camera
    per_m = 1.0 / camera.world_unit_m
    look = config.look
    renderer = GarmentRenderer(
        camera,
        inputs.mesh.faces,
        inputs.mesh.uvs,
        GarmentLook(
            rgb=inputs.rgb,
            texture=inputs.texture,
            light_dir_cam=look.light_dir_cam,
            ambient=look.ambient,
            diffuse=look.diffuse,
            inner=look.inner,
        ),
        samples=config.samples,
        near=config.near_m * per_m,
        far=config.far_m * per_m,
        garment_scale=inputs.garment_scale,
        body=inputs.body,
        body_scale=inputs.body_scale,
        body_push=config.body_push_cm / 100.0 * per_m,
    )
    poses = None if inputs.motion is None else PoseStream(inputs.motion, inputs.body)
    n_frames, size = inputs.info.n_frames, inputs.info.size
    positions = inputs.mesh.positions

    def writer(path: Path, pix_fmt: str) -> VideoWriter:
        return VideoWriter(
            path, inputs.fps, size, config.crf, config.preset, config.encoder_threads, pix_fmt
        )

    t_render = t_blend = t_debug = t_queue = 0.0
    shown = 0
    pending: deque[Future] = deque()
    with contextlib.ExitStack() as stack:
        stack.enter_context(renderer)
        video = stack.enter_context(writer(out, "yuv420p"))
        debug = None
        if debug_out is not None:
            debug = stack.enter_context(writer(debug_out, "rgb24"))
        pool = stack.enter_context(ThreadPoolExecutor(1, thread_name_prefix="encode"))
        debug_pool = stack.enter_context(ThreadPoolExecutor(1, thread_name_prefix="debug"))
        decoder = read_frames(inputs.video, "yuv420p")
        frames = stack.enter_context(ReadAhead(decoder, config.queue_frames))
        index = -1
        main_cpu = time.thread_time()
        for index, decoded in enumerate(frames):
            if index >= n_frames:
                raise InputError(inputs.video, f"yields more frames than the {n_frames} counted")
            if decoded.shape != (size[1] * 3 // 2, size[0]):
                raise InputError(inputs.video, f"frame {index} has another size than frame 0")
            t0 = time.perf_counter()
            mats = joints = None
            if poses is not None:
                mats, joints = poses.at(index)
            layer = renderer.render(positions[index], mats)
            t1 = time.perf_counter()
            frame = np.array(decoded)  # decoded frames are read-only views of ffmpeg's output
            if layer is not None:
                over_i420(frame, *layer)
                shown += 1
            t2 = time.perf_counter()
            pending.append(pool.submit(video.write, frame))
            if debug is not None:
                pending.append(
                    debug_pool.submit(
                        lambda f, i, j: debug.write(debug_frame(f, inputs, i, j)),
                        decoded,
                        index,
                        joints,
                    )
                )
            t3 = time.perf_counter()
            while len(pending) > 2 * config.queue_frames:
                pending.popleft().result()  # a writer's error is raised here
            t_render += t1 - t0
            t_blend += t2 - t1
            t_queue += time.perf_counter() - t3
            t_debug += t3 - t2
            progress(index + 1, n_frames, "composite")
        if index + 1 != n_frames:
            raise InputError(inputs.video, f"ended after {index + 1} of {n_frames} frames")
        seconds["main_thread_cpu"] = time.thread_time() - main_cpu  # render, blend, hand-offs
        t_tail = time.perf_counter()
        while pending:
            pending.popleft().result()
        seconds["decode_wait"] = frames.wait_s
    seconds["encode_tail"] = time.perf_counter() - t_tail  # the writers finishing the files
    seconds["render"] = t_render
    seconds["blend"] = t_blend
    seconds["encode_wait"] = t_queue
    seconds["submit"] = t_debug
    return shown


def run(
    video: str | Path,
    cloth: str | Path,
    camera: str | Path,
    out: str | Path,
    pose: str | Path | None = None,
    debug_out: str | Path | None = None,
    masks: str | Path | None = None,
    features: str | Path | None = None,
    config: CompositeConfig | None = None,
    progress: Progress = no_progress,
) -> CompositeReport:
    """Composite the garment of `cloth` into `video`; write `out` (and `debug_out`)."""
    config = config or CompositeConfig()
    config.validate()
    t_start = time.perf_counter()
    inputs = open_inputs(video, cloth, camera, pose, masks, features, config)
    out = Path(out)
    if debug_out is not None and Path(debug_out).resolve() == out.resolve():
        raise InputError(debug_out, "the debug video must not overwrite the output")
    seconds = {"setup": time.perf_counter() - t_start}  # reading, checks, building the body
    cpu_start = _cpu_seconds()  # the frames' CPU time only (the frame count's ffmpeg is done)
    t_frames = time.perf_counter()
    shown = composite_frames(
        inputs, out, None if debug_out is None else Path(debug_out), config, progress, seconds
    )
    seconds["frames"] = time.perf_counter() - t_frames
    seconds["total"] = time.perf_counter() - t_start
    cpu_end = _cpu_seconds()
    seconds["cpu_self"] = cpu_end[0] - cpu_start[0]
    seconds["cpu_ffmpeg"] = cpu_end[1] - cpu_start[1]
    return CompositeReport(
        out=out,
        n_frames=inputs.info.n_frames,
        size=inputs.info.size,
        fps=inputs.fps,
        garment_frames=shown,
        mesh=inputs.mesh.name,
        seconds=seconds,
    )
