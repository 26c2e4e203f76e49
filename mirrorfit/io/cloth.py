"""Cloth files: cloth.npz (the simulated garment), PC2 point caches and OBJ sequences.

cloth.npz is a plain npz (no pickles) written with fixed zip timestamps, so the same
simulation gives the same bytes.
"""

import json
import struct
import zipfile
from pathlib import Path

import numpy as np

from mirrorfit import __version__
from mirrorfit.errors import InputError
from mirrorfit.io.artifact import read_artifact
from mirrorfit.io.atomic import atomic_dir, atomic_file

CLOTH_FORMAT = "mirrorfit.cloth"
CLOTH_FORMAT_VERSION = 1
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_REQUIRED = ("rest_vertices", "faces", "uvs", "positions", "frame_time", "config")


def write_npz_deterministic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """np.savez, but with fixed timestamps and a fixed member order."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asarray(arrays[name]), allow_pickle=False)


def write_cloth(
    path: str | Path,
    rest_vertices: np.ndarray,
    faces: np.ndarray,
    uvs: np.ndarray,
    positions: np.ndarray,
    frame_time: float,
    config: dict,
    extra: dict[str, np.ndarray] | None = None,
) -> Path:
    """Write cloth.npz atomically. positions: (F, V, 3) in the pose's world units."""
    arrays = {
        "format": np.array(CLOTH_FORMAT),
        "format_version": np.array(CLOTH_FORMAT_VERSION),
        "mirrorfit_version": np.array(__version__),
        "config": np.array(json.dumps(config, sort_keys=True)),
        "rest_vertices": np.asarray(rest_vertices, np.float32),
        "faces": np.asarray(faces, np.int32),
        "uvs": np.asarray(uvs, np.float32),
        "positions": np.asarray(positions, np.float32),
        "frame_time": np.array(float(frame_time)),
    }
    arrays.update(extra or {})
    with atomic_file(path) as tmp:
        write_npz_deterministic(tmp, arrays)
    return Path(path)


def read_cloth(path: str | Path) -> dict:
    """The arrays of a cloth.npz, checked; `config` comes back as a dict."""
    arrays = read_artifact(path, CLOTH_FORMAT, CLOTH_FORMAT_VERSION, "a cloth file")
    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise InputError(path, f"cloth file lacks {', '.join(missing)}")
    arrays["config"] = json.loads(str(arrays["config"]))
    pos = arrays["positions"]
    if pos.ndim != 3 or pos.shape[1:] != arrays["rest_vertices"].shape:
        raise InputError(
            path, f"positions have shape {pos.shape}, rest vertices {arrays['rest_vertices'].shape}"
        )
    return arrays


def write_pc2(
    path: str | Path, positions: np.ndarray, frame_time: float, start_frame: float = 0.0
) -> Path:
    """A PC2 point cache (Blender, Maya): header, then float32 xyz per point per frame."""
    positions = np.asarray(positions, "<f4")
    n_frames, n_points = positions.shape[:2]
    header = struct.pack(
        "<12siiffi", b"POINTCACHE2\0", 1, n_points, float(start_frame), 1.0, n_frames
    )
    with atomic_file(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header)
            fh.write(np.ascontiguousarray(positions).tobytes())
    return Path(path)


def read_pc2(path: str | Path) -> np.ndarray:
    """(F, N, 3) float32 positions of a PC2 file."""
    raw = Path(path).read_bytes()
    magic, version, n_points, _, _, n_frames = struct.unpack("<12siiffi", raw[:32])
    if magic != b"POINTCACHE2\0" or version != 1:
        raise InputError(path, "not a PC2 point cache")
    return np.frombuffer(raw[32:], "<f4").reshape(n_frames, n_points, 3)


def _obj_text(positions: np.ndarray, faces: np.ndarray, uvs: np.ndarray | None, name: str) -> str:
    lines = [f"# mirrorfit {__version__}", f"o {name}"]
    lines += [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in positions.tolist()]
    f = faces + 1
    if uvs is not None:
        lines += [f"vt {u:.6f} {v:.6f}" for u, v in uvs.tolist()]
        lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in f.tolist()]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in f.tolist()]
    return "\n".join(lines) + "\n"


def write_obj_sequence(
    folder: str | Path,
    positions: np.ndarray,
    faces: np.ndarray,
    uvs: np.ndarray | None = None,
    name: str = "garment",
) -> Path:
    """One OBJ per frame, `<name>_000000.obj`, ..., into `folder` (written atomically)."""
    with atomic_dir(folder) as tmp:
        for k, frame in enumerate(np.asarray(positions)):
            (tmp / f"{name}_{k:06d}.obj").write_text(_obj_text(frame, faces, uvs, name))
    return Path(folder)
