"""Pose benchmark: paper section 5 on synth clips, and MediaPipe BlazePose as the peer.

    .venv/bin/python benchmarks/bench_pose.py                         # the whole grid
    .venv/bin/python benchmarks/bench_pose.py --rows 1500:fc+hog,1500:silhouette
    .venv/bin/python benchmarks/bench_pose.py --max-train-clips 20 --max-report-clips 4

Train on clips rendered from the `train` split of ../shared/mocap/splits.toml, test on clips
from its `report` split (720x540, seed 0; one render per clip under --cache, made with
`mirrorfit synth` where missing). `describe` runs once per clip (features.npz beside it).
Each row S x descriptor: `train-rvm` on all train clips, `reconstruct` every report clip from
its cached features (skin blobs from the video), `evaluate` against the clip's pose.bvh.
Further rows: the paper's own protocol (the training clips reconstructed by their own model),
report clips rendered with another seed (another suit layout and room), and BlazePose
(pose_landmark full, video mode) over the same report videos, in PA-MPJPE over the joints it
has. Every command is logged (the stage functions run in-process are logged as the command
line that does the same). The table goes to OUT/bench_pose.md, the figures to OUT/rows.json.
"""

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SHARED = ROOT.parent / "shared"
MOCAP = SHARED / "mocap" / "bandai-namco-1"
SPLITS = SHARED / "mocap" / "splits.toml"
DEFAULT_CACHE = Path("/work/data/pose720")
DESCRIPTORS = ("fc+hog", "fc", "hog", "silhouette")
FEATURES_NAME = "features.npz"  # describe's output in each clip folder (--features-name)
BASES = (512, 768, 1024, 1500)
# The order rows run in: the ones the claims need first, so a time-boxed run has them.
PRIORITY = [(1500, d) for d in DESCRIPTORS] + [(s, "fc+hog") for s in (1024, 768, 512)]
GRID = PRIORITY + [(s, d) for s in BASES for d in DESCRIPTORS if (s, d) not in PRIORITY]
MEDIAPIPE_JOINTS = {  # our position label -> BlazePose landmark indices (mean of them)
    "shoulder_l": (11,),
    "shoulder_r": (12,),
    "elbow_l": (13,),
    "elbow_r": (14,),
    "wrist_l": (15,),
    "wrist_r": (16,),
    "hip_l": (23,),
    "hip_r": (24,),
    "knee_l": (25,),
    "knee_r": (26,),
    "ankle_l": (27,),
    "ankle_r": (28,),
    "head": (7, 8),  # between the ears: the nearest BlazePose has to the skull
}


class Log:
    """Every command, with its wall time, to OUT/commands.log (and stdout)."""

    def __init__(self, path: Path):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)

    def __call__(self, line: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        with open(self.path, "a") as fh:
            fh.write(f"[{stamp}] {line}\n")
        print(f"[{stamp}] {line}", flush=True)


def mf_command(*args) -> list[str]:
    return [sys.executable, "-c", "from cli.main import main; main()", *map(str, args)]


def shown(args: list[str]) -> str:
    """A command as a person would type it (mirrorfit for the in-process entry point)."""
    entry = [sys.executable, "-c", "from cli.main import main; main()"]
    at = next((i for i in range(len(args)) if args[i : i + 3] == entry), None)
    if at is not None:
        args = [*args[:at], "mirrorfit", *args[at + 3 :]]
    return shlex.join(str(a) for a in args)


def run_logged(log: Log, args: list, cwd: Path = ROOT) -> tuple[float, str]:
    """Run a command; (wall seconds, its combined output). A failure stops the benchmark."""
    log(f"$ {shown([str(a) for a in args])}")
    start = time.perf_counter()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - start
    output = done.stdout + done.stderr
    if done.returncode != 0:
        log(f"  failed ({done.returncode}): {output.strip()[-2000:]}")
        raise SystemExit(f"command failed: {shown([str(a) for a in args])}")
    log(f"  {wall:.1f} s; {output.strip().splitlines()[-1] if output.strip() else ''}")
    return wall, output


# --- clips ------------------------------------------------------------------------


@dataclass
class Clip:
    split: str
    stem: str
    folder: Path

    @property
    def video(self) -> Path:
        return self.folder / "video.mp4"

    @property
    def masks(self) -> Path:
        return self.folder / "masks"

    @property
    def skin(self) -> Path:
        return self.folder / "skin"

    @property
    def pose(self) -> Path:
        return self.folder / "pose.bvh"

    @property
    def camera(self) -> Path:
        return self.folder / "camera.json"

    @property
    def features(self) -> Path:
        return self.folder / FEATURES_NAME

    def rendered(self) -> bool:
        return all(p.exists() for p in (self.video, self.masks, self.pose, self.camera))


def split_clips(cache: Path, split: str, limit: int | None, folder: str | None = None):
    names = tomllib.loads(SPLITS.read_text())[split]
    if limit:
        names = names[:: max(1, len(names) // limit)][:limit]
    return [Clip(split, Path(n).stem, cache / (folder or split) / Path(n).stem) for n in names]


def ensure_rendered(log: Log, clip: Clip, size: str, seed: int, frames: str | None = None):
    if clip.rendered():
        return
    args = ["--motion", MOCAP / f"{clip.stem}.bvh", "--out", clip.folder, "--size", size]
    args += ["--seed", seed, "--quiet"] + (["--frames", frames] if frames else [])
    run_logged(log, ["nice", "-n", "10", *mf_command("synth", *args)])


def ensure_features(log: Log, clip: Clip) -> None:
    """describe once per clip, in-process (174 interpreter starts would cost minutes)."""
    if clip.features.exists():
        return
    from mirrorfit.stages import describe as describe_stage

    log(
        f"$ mirrorfit describe --video {clip.video} --masks {clip.masks} "
        f"--out {clip.features} -q   # in-process"
    )
    report = describe_stage.run(clip.video, clip.masks, clip.features)
    log(f"  {report.n_frames} frames, {report.frames_per_second:.1f} frames/s")


def set_features_name(name: str) -> None:
    global FEATURES_NAME
    FEATURES_NAME = name


def n_frames_of(clip: Clip) -> int:
    return int(json.loads((clip.folder / "meta.json").read_text())["n_frames"])


# --- our rows ---------------------------------------------------------------------


@dataclass
class Row:
    name: str
    basis: int | None
    descriptor: str
    test_set: str
    clips: int = 0
    frames: int = 0
    mean_angular_deg: float = float("nan")
    pa_mpjpe_mm: float = float("nan")
    pa_mpjpe_limbs_mm: float = float("nan")
    mpjpe_mm: float = float("nan")
    relevance_vectors: int | None = None
    train_s: float | None = None
    train_frames: int | None = None
    reconstruct_fps: float | None = None
    detected: float | None = None
    cpu_ms_per_frame: float | None = None
    per_clip: dict = field(default_factory=dict)


TRAIN_CONFIG: Path | None = None  # --train-config: a train-rvm TOML under the rows' overrides


def train_model(log: Log, train: list[Clip], skin: list[Clip], out: Path, basis, descriptor):
    """train-rvm's stage in-process: the train clips' triples, plus a few short clips that
    also carry a video and synth's skin/ masks for the skin classifier (the command line
    wants a video for every clip or none; the stage takes them where given)."""
    from mirrorfit.config import load_config
    from mirrorfit.rvm.config import TrainRVMConfig
    from mirrorfit.stages import train_rvm as stage

    clips = [stage.Clip(c.features, c.pose, c.camera) for c in train]
    clips += [stage.Clip(c.features, c.pose, c.camera, c.video, c.skin) for c in skin]
    triples = " ".join(
        f"--features {c.features} --pose {c.pose} --camera {c.camera}" for c in train[:2]
    )
    log(
        f"$ mirrorfit train-rvm {triples} ... ({len(train)} train triples, then {len(skin)} "
        f"skin triples with --video/--skin-masks) --descriptor {descriptor} --basis {basis} "
        + (f"--config {TRAIN_CONFIG} " if TRAIN_CONFIG else "")
        + f"--out {out}   # in-process: mirrorfit.stages.train_rvm.run"
    )
    overrides = {"descriptor": {"kind": descriptor}, "regressor": {"n_basis": basis}}
    config = load_config(TrainRVMConfig, TRAIN_CONFIG, overrides, "train_rvm")
    result = stage.run(clips, out, config)
    log(
        f"  {result.n_trained} training frames, {result.n_relevant} of {result.n_basis} basis "
        f"functions relevant, converged {result.converged}, skin {result.skin}; "
        + ", ".join(f"{k} {v:.1f} s" for k, v in result.seconds.items())
    )
    return result


def train_basis_sweep(
    log: Log, clips: list[Clip], skin_from: Path, models: Path, kind: str, bases: list[int]
) -> None:
    """Models for several S on one descriptor kind: the descriptors (most of train-rvm's time)
    are computed once, then one RVM per S; the skin classifier is the one in `skin_from`
    (trained by train-rvm on the same skin clips with the same seed). Each model's training
    time is the shared descriptor time plus its own RVM's."""
    from mirrorfit.config import load_config, to_dict
    from mirrorfit.io.bvh import read_bvh
    from mirrorfit.io.camera import read_camera
    from mirrorfit.io.features import read_features
    from mirrorfit.io.rvm_model import load_pose_model, save_pose_model
    from mirrorfit.rvm.config import TrainRVMConfig
    from mirrorfit.rvm.model import PoseModel, make_descriptor, make_regressor, output_scale
    from mirrorfit.skeleton.model import Motion
    from mirrorfit.skeleton.pose_vector import PoseEncoder
    from mirrorfit.stages.train_rvm import concat_features

    log(
        f"# in-process: train-rvm's steps for --descriptor {kind} and --basis "
        f"{', '.join(map(str, bases))} over the same {len(clips)} triples, descriptors once"
    )
    start = time.perf_counter()
    config = load_config(TrainRVMConfig, None, {"descriptor": {"kind": kind}}, "train_rvm")
    feats = [read_features(c.features) for c in clips]
    motions = [read_bvh(c.pose) for c in clips]
    cameras = [read_camera(c.camera) for c in clips]
    usable = [f.has_person & np.all(f.box[:, 2:] > 0, axis=1) for f in feats]
    skeleton = motions[0].skeleton
    values = np.concatenate([m.values[u] for m, u in zip(motions, usable, strict=True)])
    encoder = PoseEncoder(root=config.pose_root or None, camera_relative=config.camera_relative)
    encoder.fit(Motion(skeleton, values, motions[0].frame_time))
    targets = np.concatenate(
        [
            encoder.encode(Motion(skeleton, m.values[u], m.frame_time), cam, f.box[u])
            for m, cam, f, u in zip(motions, cameras, feats, usable, strict=True)
        ]
    )
    features = concat_features(feats)
    usable_all = np.concatenate(usable)
    features.has_person = features.has_person & usable_all
    describe_config = feats[0].config
    del feats
    descriptor = make_descriptor(config).fit(features)
    x = descriptor.transform(features)[usable_all]
    del features
    shared = time.perf_counter() - start
    log(f"  descriptors of {len(x)} frames: {shared:.1f} s")
    skin = load_pose_model(skin_from).skin
    for basis in bases:
        t0 = time.perf_counter()
        overrides = {"descriptor": {"kind": kind}, "regressor": {"n_basis": basis}}
        config = load_config(TrainRVMConfig, None, overrides, "train_rvm")
        scale = output_scale(config, targets.shape[1])  # as train-rvm
        regressor = make_regressor(config).fit(x, targets, scale, descriptor.part_sizes)
        out = models / f"rvm_{kind}_{basis}.npz"
        save_pose_model(out, PoseModel(descriptor, regressor, encoder, skin, describe_config),
                        to_dict(config))  # fmt: skip
        own = time.perf_counter() - t0
        out.with_suffix(".train_s").write_text(f"{shared + own:.1f}\n")
        log(
            f"  {out}: S={basis}, {regressor.n_relevant_} relevant, RVM {own:.1f} s, "
            f"converged {regressor.converged_}"
        )


def relevance_count(model_path: Path) -> int:
    from mirrorfit.io.rvm_model import load_pose_model

    model = load_pose_model(model_path)
    return int(model.regressor.relevance_vectors_.shape[0])


def limb_pa_mpjpe(pred_bvh: Path, truth_bvh: Path) -> np.ndarray:
    """Per-frame PA-MPJPE (mm) over the 12 limb joints (no head), for BlazePose's comparison."""
    from mirrorfit.evaluate.compare import position_joints, world_positions_mm
    from mirrorfit.evaluate.metrics import pa_mpjpe
    from mirrorfit.io.bvh import read_bvh

    out = []
    for path in (pred_bvh, truth_bvh):
        motion = read_bvh(path)
        out.append(world_positions_mm(motion, position_joints(motion.skeleton))[0][:, :12])
    return pa_mpjpe(out[0], out[1]).mean(axis=1)


def reconstruct_and_evaluate(
    log: Log, model: Path, clips: list[Clip], preds: Path, row: Row, from_masks: bool = False
):
    """Reconstruct each clip from its features (or masks), evaluate it; fill the row's figures.

    Each clip's figures are kept beside its prediction (STEM.json) and reused while they are
    newer than the model, so a rerun that assembles the table repeats no work."""
    from mirrorfit.stages import evaluate as evaluate_stage
    from mirrorfit.stages import reconstruct as reconstruct_stage

    totals = {"angular": 0.0, "pa": 0.0, "pa_limbs": 0.0, "mpjpe": 0.0, "seconds": 0.0, "cpu": 0.0}
    frames = 0
    for clip in clips:
        pred = preds / f"{clip.stem}.bvh"
        figures_path = pred.with_suffix(".json")
        if figures_path.exists() and figures_path.stat().st_mtime > model.stat().st_mtime:
            figures = json.loads(figures_path.read_text())
        else:
            source = ("masks", clip.masks) if from_masks else ("features", clip.features)
            log(
                f"$ mirrorfit reconstruct --video {clip.video} --rvm {model} --camera "
                f"{clip.camera} --{source[0]} {source[1]} --out {pred} -q   # in-process"
            )
            result = reconstruct_stage.run(
                clip.video, model, clip.camera, pred, **{source[0]: source[1]}
            )
            if result.warning():
                log(f"  warning: {result.warning()}")
            log(f"$ mirrorfit evaluate --pred {pred} --truth {clip.pose}   # in-process")
            c = evaluate_stage.run([pred], clip.pose).comparisons[0]
            figures = {
                "frames": result.n_frames,
                "angular": c.mean_angular_deg,
                "pa": c.mean_pa_mpjpe_mm,
                "pa_limbs": float(limb_pa_mpjpe(pred, clip.pose).mean()),
                "mpjpe": c.mean_mpjpe_mm,
                "root_mm": c.mean_root_mm,
                "seconds": result.seconds["total"],
                "cpu": result.seconds["cpu"],
                "rigid_moved": result.corrected,
                "filled": len(result.filled),
            }
            figures_path.write_text(json.dumps(figures) + "\n")
        n = figures["frames"]
        log(
            f"  {clip.stem}: {n} frames, {figures['angular']:.2f} deg, PA-MPJPE "
            f"{figures['pa']:.1f} mm, root {figures['root_mm']:.0f} mm, "
            f"{n / figures['seconds']:.1f} frames/s, "
            f"{1000 * figures['cpu'] / n:.1f} ms CPU per frame"
        )
        for key in ("angular", "pa", "pa_limbs", "mpjpe"):
            totals[key] += figures[key] * n
        totals["seconds"] += figures["seconds"]
        totals["cpu"] += figures["cpu"]
        frames += n
        row.per_clip[clip.stem] = {
            "frames": n,
            "mean_angular_deg": round(figures["angular"], 3),
            "pa_mpjpe_mm": round(figures["pa"], 2),
            "root_mm": round(figures["root_mm"], 1),
        }
    row.clips, row.frames = len(clips), frames
    row.mean_angular_deg = totals["angular"] / frames
    row.pa_mpjpe_mm = totals["pa"] / frames
    row.pa_mpjpe_limbs_mm = totals["pa_limbs"] / frames
    row.mpjpe_mm = totals["mpjpe"] / frames
    row.reconstruct_fps = frames / totals["seconds"] if totals["seconds"] > 0 else None
    row.cpu_ms_per_frame = 1000.0 * totals["cpu"] / max(frames, 1)


# --- BlazePose --------------------------------------------------------------------


def blazepose_landmarks(log: Log, clip: Clip) -> tuple[np.ndarray, float, float]:
    """World landmarks (F, 33, 3) in metres (NaN where no pose was found), frames/s and CPU
    seconds."""
    cached = clip.folder / "blazepose_world.npz"
    if cached.exists():
        with np.load(cached) as data:
            return data["world"], float(data["fps"]), float(data["cpu"])
    import mediapipe as mp

    from mirrorfit.io.video import read_frames

    log(
        f"# BlazePose on {clip.video}: mp.solutions.pose.Pose(static_image_mode=False, "
        "model_complexity=1, smooth_landmarks=True)"
    )
    rows = []
    start = time.perf_counter()
    cpu = time.process_time()
    with mp.solutions.pose.Pose(
        static_image_mode=False, model_complexity=1, smooth_landmarks=True
    ) as pose:
        for rgb in read_frames(clip.video):
            found = pose.process(rgb).pose_world_landmarks
            if found is None:
                rows.append(np.full((33, 3), np.nan))
            else:
                rows.append(np.array([[p.x, p.y, p.z] for p in found.landmark]))
    fps = len(rows) / (time.perf_counter() - start)
    cpu = time.process_time() - cpu
    world = np.array(rows)
    np.savez(cached, world=world, fps=fps, cpu=cpu)
    return world, fps, cpu


def blazepose_row(log: Log, clips: list[Clip]) -> Row:
    from mirrorfit.evaluate.compare import position_joints, world_positions_mm
    from mirrorfit.evaluate.metrics import POSITION_ROLES, pa_mpjpe
    from mirrorfit.io.bvh import read_bvh

    labels = [label for _, label in POSITION_ROLES]
    row = Row("BlazePose full (video mode)", None, "-", "report")
    pa, pa_limbs, frames, detected, seconds, cpu_total = [], [], 0, 0, 0.0, 0.0
    for clip in clips:
        world, fps, cpu = blazepose_landmarks(log, clip)
        seconds += len(world) / fps
        cpu_total += cpu
        ours = (
            np.stack(
                [world[:, list(MEDIAPIPE_JOINTS[label])].mean(axis=1) for label in labels], axis=1
            )
            * 1000.0
        )  # metres -> mm
        truth = read_bvh(clip.pose)
        truth_pos = world_positions_mm(truth, position_joints(truth.skeleton))[0]
        if len(ours) != len(truth_pos):
            raise SystemExit(f"{clip.video}: {len(ours)} frames but pose.bvh {len(truth_pos)}")
        found = np.all(np.isfinite(ours), axis=(1, 2))
        frames += len(ours)
        detected += int(found.sum())
        if found.any():
            pa.append(pa_mpjpe(ours[found], truth_pos[found]).mean(axis=1).sum())
            pa_limbs.append(pa_mpjpe(ours[found, :12], truth_pos[found, :12]).mean(axis=1).sum())
        row.per_clip[clip.stem] = {"frames": len(ours), "detected": int(found.sum())}
        log(f"  {clip.stem}: BlazePose found a pose in {found.sum()}/{len(ours)} frames")
    row.clips, row.frames = len(clips), frames
    row.pa_mpjpe_mm = float(np.sum(pa) / max(detected, 1))
    row.pa_mpjpe_limbs_mm = float(np.sum(pa_limbs) / max(detected, 1))
    row.detected = detected / max(frames, 1)
    row.reconstruct_fps = frames / seconds if seconds > 0 else None
    row.cpu_ms_per_frame = 1000.0 * cpu_total / max(frames, 1)
    return row


# --- the table --------------------------------------------------------------------


def fmt(value, spec: str) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "-"
    return format(value, spec)


def write_table(path: Path, rows: list[Row], note: str) -> None:
    header = (
        "| row | S | descriptor | test clips (frames) | mean angular error (deg) | PA-MPJPE (mm) "
        "| PA-MPJPE 12 limb joints (mm) | MPJPE (mm) | relevance vectors | training (s) "
        "| reconstruct (frames/s) | reconstruct CPU (ms/frame) |"
    )
    lines = [header, "|" + "---|" * 12]
    for r in rows:
        test = f"{r.test_set}: {r.clips} ({r.frames})"
        if r.detected is not None:
            test += f", pose found in {100 * r.detected:.1f} %"
        lines.append(
            f"| {r.name} | {r.basis or '-'} | {r.descriptor} | {test} "
            f"| {fmt(r.mean_angular_deg, '.2f')} | {fmt(r.pa_mpjpe_mm, '.1f')} "
            f"| {fmt(r.pa_mpjpe_limbs_mm, '.1f')} | {fmt(r.mpjpe_mm, '.1f')} "
            f"| {fmt(r.relevance_vectors, 'd')} | {fmt(r.train_s, '.0f')} "
            f"| {fmt(r.reconstruct_fps, '.1f')} | {fmt(r.cpu_ms_per_frame, '.1f')} |"
        )
    path.write_text("\n".join(lines) + "\n\n" + note + "\n")
    path.with_name("rows.json").write_text(json.dumps([asdict(r) for r in rows], indent=1) + "\n")


def parse_rows(text: str) -> list[tuple[int, str]]:
    if text in ("all", "grid"):
        return GRID
    if text == "priority":
        return PRIORITY
    rows = []
    for item in text.split(","):
        basis, _, descriptor = item.partition(":")
        if int(basis) not in BASES or descriptor not in DESCRIPTORS:
            raise SystemExit(f"--rows: {item!r} is not S:descriptor with S in {BASES}")
        rows.append((int(basis), descriptor))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="per-clip renders")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench_pose")
    parser.add_argument("--rows", default="priority", help="S:descriptor,... or priority, all")
    parser.add_argument("--size", default="720x540")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-train-clips", type=int, default=None)
    parser.add_argument("--max-report-clips", type=int, default=None)
    parser.add_argument("--skin-clips", type=int, default=6, help="train clips with skin/ truth")
    parser.add_argument("--skin-frames", default="0:60", help="frames of each skin clip")
    parser.add_argument("--train-eval-clips", type=int, default=None, help="training-clip row")
    parser.add_argument("--seed1-clips", type=int, default=3, help="report clips at --seed 1")
    parser.add_argument("--hd-clips", type=int, default=2, help="report clips at 1440x1080")
    parser.add_argument("--hd-frames", default="0:150", help="frames of each 1440x1080 clip")
    parser.add_argument("--no-blazepose", action="store_true")
    parser.add_argument(
        "--train-config", type=Path, default=None, help="train-rvm TOML for every trained row"
    )
    parser.add_argument("--no-train-row", action="store_true")
    parser.add_argument("--no-train", action="store_true", help="skip rows without a model")
    parser.add_argument(
        "--features-name", default="features.npz", help="describe's file name in each clip"
    )
    parser.add_argument(
        "--only",
        choices=("all", "blazepose", "features", "describe", "train", "sweep"),
        default="all",
        help="blazepose: only its row; features: only render and describe; describe: only "
        "describe the clips already rendered; train: only the rows' models; sweep: the rows' "
        "models of one descriptor, its descriptors computed once",
    )
    args = parser.parse_args(argv)
    set_features_name(args.features_name)
    global TRAIN_CONFIG
    TRAIN_CONFIG = args.train_config

    log = Log(args.out / "commands.log")
    log(f"# bench_pose {' '.join(sys.argv[1:])}")
    train = split_clips(args.cache, "train", args.max_train_clips)
    report = split_clips(args.cache, "report", args.max_report_clips)
    if args.only == "describe":
        for clip in train + report:
            if clip.rendered():
                ensure_features(log, clip)
        return 0
    if args.only == "blazepose":
        for clip in report:
            ensure_rendered(log, clip, args.size, args.seed)
        row = blazepose_row(log, report)
        write_table(args.out / "bench_pose_blazepose.md", [row], "BlazePose alone.")
        print((args.out / "bench_pose_blazepose.md").read_text())
        return 0
    # Skin truth (skin/ masks) from synth, for the skin classifier: a few short train clips.
    skin = [
        Clip("skin", c.stem, args.cache / "skin" / c.stem)
        for c in split_clips(args.cache, "train", args.skin_clips)
    ]
    seed1 = split_clips(args.cache, "report", args.seed1_clips, folder="report_seed1")
    big = (
        split_clips(args.cache, "report", args.hd_clips, folder="report_1440")
        if args.hd_clips
        else []
    )
    if args.only in ("train", "sweep"):
        report, seed1, big = [], [], []
    for clip in train + report:
        ensure_rendered(log, clip, args.size, args.seed)
    for clip in skin:
        ensure_rendered(log, clip, args.size, args.seed, args.skin_frames)
        if not clip.skin.is_dir():
            raise SystemExit(f"{clip.folder} has no skin/ masks: render it with a synth that does")
    for clip in seed1:
        ensure_rendered(log, clip, args.size, args.seed + 1)
    for clip in big:
        ensure_rendered(log, clip, "1440x1080", args.seed, args.hd_frames)
    for clip in train + report + skin + seed1:
        ensure_features(log, clip)
    train_frames = sum(n_frames_of(c) for c in train)
    log(f"# {len(train)} train clips ({train_frames} frames), {len(report)} report clips")
    if args.only == "features":
        return 0

    rows: list[Row] = []
    skin_frames = sum(n_frames_of(c) for c in skin)
    note = (
        f"Synth clips {args.size}, seed {args.seed}: trained on {len(train)} `train` clips "
        f"({train_frames} frames) and {len(skin)} short clips of `train` motions with synth's "
        f"skin/ masks for the skin classifier ({skin_frames} frames); tested on {len(report)} "
        "`report` clips. Angular error: mean absolute wrapped Euler-angle error over the "
        "regressed joints; PA-MPJPE over the limb joints and head after a similarity Procrustes "
        "per frame (BlazePose: its ears' midpoint stands for the head; the 12-limb-joint column "
        "leaves the head out for everyone). Reconstruct from cached features (skin blobs "
        "detected in the decoded video), except the 1440x1080 row (from masks, decoding "
        "included). Wall-clock frames/s on the shared 2-core machine while other jobs ran (its "
        "load average went from 4 to 30 over the run), so CPU ms per frame (all threads and "
        "ffmpeg) is the steadier figure. "
        "Commands: commands.log."
    )
    models = args.out / "models"
    if args.only == "sweep":
        wanted = parse_rows(args.rows)
        kinds = {d for _, d in wanted}
        if len(kinds) != 1:
            raise SystemExit("--only sweep: --rows must share one descriptor")
        kind = kinds.pop()
        skin_from = models / f"rvm_{kind}_1500.npz"
        train_basis_sweep(log, train + skin, skin_from, models, kind, [b for b, _ in wanted])
        return 0
    if args.only == "train":
        for basis, descriptor in parse_rows(args.rows):
            model = models / f"rvm_{descriptor}_{basis}.npz"
            if not model.exists():
                result = train_model(log, train, skin, model, basis, descriptor)
                model.with_suffix(".train_s").write_text(f"{result.seconds['total']:.1f}\n")
        return 0
    for basis, descriptor in parse_rows(args.rows):
        name = f"S={basis} {descriptor}"
        model = models / f"rvm_{descriptor}_{basis}.npz"
        row = Row(name, basis, descriptor, "report", train_frames=train_frames)
        if not model.exists() and args.no_train:
            log(f"# {model} missing: row {name} left out (--no-train)")
            continue
        if model.exists():
            log(f"# {model} exists: training not repeated (time from its log entry)")
            stamp = model.with_suffix(".train_s")
            row.train_s = float(stamp.read_text()) if stamp.exists() else None
        else:
            result = train_model(log, train, skin, model, basis, descriptor)
            row.train_s = result.seconds["total"]
            model.with_suffix(".train_s").write_text(f"{row.train_s:.1f}\n")
        row.relevance_vectors = relevance_count(model)
        preds = args.out / "preds" / f"{descriptor}_{basis}"
        reconstruct_and_evaluate(log, model, report, preds, row)
        rows.append(row)
        write_table(args.out / "bench_pose.md", rows, note)
        if (basis, descriptor) == (1500, "fc+hog") and not args.no_train_row:
            own = Row("paper protocol: the training clips", basis, descriptor, "train")
            subset = split_clips(args.cache, "train", args.train_eval_clips)
            reconstruct_and_evaluate(log, model, subset, args.out / "preds" / "train_own", own)
            own.relevance_vectors, own.train_s = row.relevance_vectors, row.train_s
            rows.append(own)
            other = Row("report clips rendered with --seed 1", basis, descriptor, "report seed 1")
            reconstruct_and_evaluate(log, model, seed1, args.out / "preds" / "seed1", other)
            other.relevance_vectors, other.train_s = row.relevance_vectors, row.train_s
            rows.append(other)
            if big:
                hd = Row("1440x1080 from masks (model of 720x540)", basis, descriptor, "report HD")
                reconstruct_and_evaluate(
                    log, model, big, args.out / "preds" / "hd", hd, from_masks=True
                )
                hd.relevance_vectors, hd.train_s = row.relevance_vectors, row.train_s
                rows.append(hd)
            write_table(args.out / "bench_pose.md", rows, note)
    if not args.no_blazepose:
        rows.append(blazepose_row(log, report))
        write_table(args.out / "bench_pose.md", rows, note)
    print((args.out / "bench_pose.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
