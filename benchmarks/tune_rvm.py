"""Descriptor and RVM settings compared on train-split clips (never the report split).

    python benchmarks/tune_rvm.py --clips /work/data/pose720/train --val-styles old,sad \
        --variant kind=fc+hog --variant kind=fc+hog,hog_mode=block --variant kind=silhouette

Clips whose style (the third part of dataset-1_<motion>_<style>_001) is in --val-styles,
or whose motion (the second part) is in --val-motions, validate; the rest train. Each
variant is `key=value,...` over DescriptorConfig and RegressorConfig fields. Prints per
variant: mean absolute angle error (degrees, wrapped, over the regressed rotation channels,
from the pose vectors' (sin, cos) pairs) on the validation and training frames, PA-MPJPE on
the validation frames (mm, over the limbs' joints and the head, after a similarity
Procrustes per frame, the pose vectors decoded to motions), relevant vectors, and times.
With --smooth S1,S2 (seconds) the validation predictions are also scored after reconstruct's
temporal prior (mirrorfit.reconstruct.smooth, per clip).
"""

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from mirrorfit.config import from_dict
from mirrorfit.reconstruct.smooth import smooth_vectors
from mirrorfit.rvm.config import DescriptorConfig, RegressorConfig, TrainRVMConfig
from mirrorfit.rvm.kmeans import nearest
from mirrorfit.rvm.model import make_descriptor, make_regressor, output_scale
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import Motion
from mirrorfit.skeleton.pose_vector import PoseEncoder
from mirrorfit.skeleton.roles import find_roles
from mirrorfit.stages.train_rvm import Clip, _load, _usable, concat_features


def angle_error_deg(pred: np.ndarray, truth: np.ndarray) -> float:
    a = np.arctan2(pred[:, 3::2], pred[:, 4::2])
    b = np.arctan2(truth[:, 3::2], truth[:, 4::2])
    return float(np.degrees(np.abs(np.angle(np.exp(1j * (a - b))))).mean())


# The joints PA-MPJPE compares (as the evaluate stage): the limbs' joints and the head.
POSITION_ROLES = (
    "upper_arm_l", "upper_arm_r", "forearm_l", "forearm_r", "hand_l", "hand_r",
    "thigh_l", "thigh_r", "shin_l", "shin_r", "foot_l", "foot_r", "head",
)  # fmt: skip


def similarity_align(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(F, K, 3) `pred` moved onto `truth` per frame by the least-squares similarity."""
    p = pred - pred.mean(axis=1, keepdims=True)
    t = truth - truth.mean(axis=1, keepdims=True)
    u, s, vt = np.linalg.svd(np.einsum("fki,fkj->fij", t, p))
    d = np.ones_like(s)
    d[:, 2] = np.where(np.linalg.det(u @ vt) < 0, -1.0, 1.0)
    rot = u @ (d[:, :, None] * vt)
    scale = np.sum(s * d, axis=1) / np.maximum(np.einsum("fki,fki->f", p, p), 1e-300)
    return scale[:, None, None] * np.einsum("fij,fkj->fki", rot, p) + truth.mean(1, keepdims=True)


def pa_mpjpe_mm(pred, truth, items, encoder, joints) -> float:
    """Mean PA-MPJPE (mm) of the pose vectors decoded per clip (each clip's camera, boxes)."""
    errors, start = [], 0
    for item in items:
        u = _usable(item.features)
        stop = start + int(u.sum())
        boxes = item.features.box[u]
        unit_mm = 1000.0 * item.camera.world_unit_m
        pos = [
            forward_kinematics(
                encoder.skeleton_, encoder.decode(v, item.camera, boxes, 0.04).values
            )[0][:, joints]
            for v in (pred[start:stop], truth[start:stop])
        ]
        errors.append(unit_mm * np.linalg.norm(similarity_align(*pos) - pos[1], axis=-1))
        start = stop
    return float(np.concatenate(errors).mean())


def renormalised(vectors: np.ndarray) -> np.ndarray:
    """Each (sin, cos) pair divided by its length (as the decoder does)."""
    out = vectors.copy()
    norm = np.hypot(out[:, 3::2], out[:, 4::2])
    norm = np.where(norm > 0, norm, 1.0)
    out[:, 3::2] /= norm
    out[:, 4::2] /= norm
    return out


def parse_variant(text: str) -> TrainRVMConfig:
    descriptor, regressor = {}, {}
    d_fields = {f.name: f for f in dataclasses.fields(DescriptorConfig)}
    for item in filter(None, text.split(",")):
        key, value = item.split("=")
        try:
            parsed = int(value)
        except ValueError:
            try:
                parsed = float(value)
            except ValueError:
                parsed = {"true": True, "false": False}.get(value, value)
        if key in d_fields:
            if d_fields[key].type in (float, "float") and isinstance(parsed, int):
                parsed = float(parsed)
            descriptor[key] = parsed
        else:
            if key in ("width", "width_scale", "tol") and isinstance(parsed, int):
                parsed = float(parsed)
            regressor[key] = parsed
    base = TrainRVMConfig()
    return dataclasses.replace(
        base,
        descriptor=from_dict(DescriptorConfig, descriptor, "variant"),
        regressor=from_dict(RegressorConfig, regressor, "variant"),
    )


def load(folders: list[Path], step: int, name: str):
    """The clips, every `step`-th frame (neighbouring frames are nearly the same pose)."""
    items = [_load(Clip(f / name, f / "pose.bvh", f / "camera.json")) for f in folders]
    if step > 1:
        for item in items:
            keep = np.arange(0, item.features.n_frames, step)
            item.features = item.features.subset(keep)
            item.motion = Motion(item.motion.skeleton, item.motion.values[keep], 0.04)
    return items


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--clips", type=Path, required=True)
    parser.add_argument("--val-styles", default="old,sad")
    parser.add_argument(
        "--val-motions", default="", help="clips of these motions validate too (e.g. call,slash)"
    )
    parser.add_argument("--variant", action="append", default=[])
    parser.add_argument("--max-clips", type=int, default=0)
    parser.add_argument("--train-step", type=int, default=1, help="every so many frames")
    parser.add_argument("--val-step", type=int, default=1)
    parser.add_argument("--features-name", default="features.npz", help="file in each clip")
    parser.add_argument("--smooth", default="", help="temporal prior sigmas (s), comma-separated")
    args = parser.parse_args()
    folders = sorted(p.parent for p in args.clips.glob(f"*/{args.features_name}"))
    if args.max_clips:
        folders = folders[: args.max_clips]
    styles = set(filter(None, args.val_styles.split(",")))
    motions = set(filter(None, args.val_motions.split(",")))
    val = [f for f in folders if f.name.split("_")[2] in styles or f.name.split("_")[1] in motions]
    train = [f for f in folders if f not in val]
    t0 = time.perf_counter()
    train_items, val_items = (
        load(train, args.train_step, args.features_name),
        load(val, args.val_step, args.features_name),
    )
    print(f"{len(train)} training clips, {len(val)} validation clips; read in "
          f"{time.perf_counter() - t0:.1f} s")  # fmt: skip
    skeleton = train_items[0].motion.skeleton

    def targets(items, encoder):
        out = []
        for item in items:
            u = _usable(item.features)
            motion = Motion(skeleton, item.motion.values[u], item.motion.frame_time)
            out.append(encoder.encode(motion, item.camera, item.features.box[u]))
        return np.concatenate(out)

    values = np.concatenate([i.motion.values[_usable(i.features)] for i in train_items])
    encoder = PoseEncoder().fit(Motion(skeleton, values, 0.04))
    y_train, y_val = targets(train_items, encoder), targets(val_items, encoder)
    f_train = concat_features([i.features for i in train_items])
    f_val = concat_features([i.features for i in val_items])
    u_train, u_val = _usable(f_train), _usable(f_val)
    f_train.has_person &= u_train
    f_val.has_person &= u_val
    print(f"{len(y_train)} training frames, {len(y_val)} validation frames, "
          f"{encoder.n_features_} pose values")  # fmt: skip
    mean_pose = angle_error_deg(np.repeat(y_train.mean(0, keepdims=True), len(y_val), 0), y_val)
    joints = [find_roles(skeleton)[role] for role in POSITION_ROLES]
    mean_vec = np.repeat(y_train.mean(0, keepdims=True), len(y_val), 0)
    mean_pa = pa_mpjpe_mm(mean_vec, y_val, val_items, encoder, joints)
    print(f"baseline (mean training pose): {mean_pose:.2f} deg, PA-MPJPE {mean_pa:.1f} mm")
    cache = {}

    def part(config: TrainRVMConfig, kind: str):
        """One part's descriptor (train, val), from a single-part FrameDescriptor; with the
        same seed each part's codebook is the one the combined descriptor learns."""
        single = dataclasses.replace(config.descriptor, kind=kind)
        key = repr(single)
        if key not in cache:
            d = make_descriptor(dataclasses.replace(config, descriptor=single)).fit(f_train)
            cache[key] = (d.transform(f_train)[u_train], d.transform(f_val)[u_val])
        return cache[key]

    for text in args.variant or ["kind=fc+hog"]:
        config = parse_variant(text)
        t0 = time.perf_counter()
        if config.descriptor.kind == "fc+hog":  # FC and box from "fc", HOG from "hog"
            fc, hog = part(config, "fc"), part(config, "hog")
            n_hog = config.descriptor.n_hog
            x_train = np.concatenate([fc[0][:, :-4], hog[0][:, :n_hog], fc[0][:, -4:]], axis=1)
            x_val = np.concatenate([fc[1][:, :-4], hog[1][:, :n_hog], fc[1][:, -4:]], axis=1)
            parts = [fc[0].shape[1] - 4, n_hog, 4]
        else:
            x_train, x_val = part(config, config.descriptor.kind)
            n_box = 4 * (config.descriptor.kind != "silhouette" or config.descriptor.sil_box)
            parts = [x_train.shape[1] - n_box] + [n_box] * (n_box > 0)
        t_desc = time.perf_counter() - t0
        t0 = time.perf_counter()
        regressor = make_regressor(config).fit(
            x_train, y_train, output_scale(config, y_train.shape[1]), parts
        )
        t_rvm = time.perf_counter() - t0
        pred = regressor.predict(x_val)
        err_val = angle_error_deg(pred, y_val)
        nn = nearest(x_val, x_train)[0][:, 0]
        err_nn = angle_error_deg(y_train[nn], y_val)
        err_train = angle_error_deg(regressor.predict(x_train), y_train)
        pa_val = pa_mpjpe_mm(pred, y_val, val_items, encoder, joints)
        smoothed = ""
        for sigma in filter(None, args.smooth.split(",")):
            out, start = pred.copy(), 0
            for item in val_items:
                u = _usable(item.features)
                rows = slice(start, start + int(u.sum()))
                times = np.flatnonzero(u) * 0.04 * args.val_step  # kept frames, 25 fps
                out[rows] = smooth_vectors(pred[rows], times, float(sigma))
                start = rows.stop
            out = renormalised(out)
            smoothed += (
                f"  smooth {sigma} s: {angle_error_deg(out, y_val):.2f} deg, "
                f"PA {pa_mpjpe_mm(out, y_val, val_items, encoder, joints):.1f} mm"
            )
        print(
            f"{text:50s} val {err_val:6.2f} deg  PA {pa_val:5.1f} mm  train {err_train:6.2f} deg  "
            f"1-NN {err_nn:6.2f}  "
            f"{regressor.n_relevant_:4d}/{len(regressor.basis_)} relevant  "
            f"width {regressor.width_:.3f}  descriptor {t_desc:.0f} s  rvm {t_rvm:.0f} s"
            + smoothed,
            flush=True,
        )


if __name__ == "__main__":
    main()
