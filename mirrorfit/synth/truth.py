"""markers.npz: where each suit square is seen in each synth frame (the truth for markers).

Squares are the cells of the suit's layout table (meta.json `suit.cells`): square k is row
k // columns, column k % columns; cells no chart reaches never show (area 0 throughout).

| key | shape, dtype | meaning |
|---|---|---|
| `centroid_px` | (F, S, 2) float32 | x, y: centroid of the square's visible pixels (0 if none) |
| `area_px` | (F, S) int32 | visible pixels (centre inside the square, depth-tested); 0 hidden |
| `hue_class` | (S,) int8 | 0 cyan, 1 purple, 2 red |
| `frame_size` | (2,) int64 | width, height |

plus `format` ("mirrorfit.markers"), `format_version`, `mirrorfit_version` and `config` (JSON).
Pixel coordinates are OpenCV's, as the camera's: pixel (column c, row r) has its centre at
x = c, y = r. A pixel belongs to a square when its centre lies on the square (the renderer's
surface ids, render/shaders.py), so `area_px` is the square's seen area in pixels.
While a clip renders, the per-frame rows go to .npy memmaps in a scratch folder, so memory
stays flat in the clip's length.
"""

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np

from mirrorfit import __version__
from mirrorfit.errors import InputError
from mirrorfit.io.artifact import read_artifact

MARKERS_FORMAT = "mirrorfit.markers"
MARKERS_FORMAT_VERSION = 1
_REQUIRED = ("centroid_px", "area_px", "hue_class", "frame_size")


class MarkerTruthWriter:
    """Collects one row per frame (from any thread: rows are disjoint) and writes markers.npz."""

    def __init__(self, scratch: Path, n_frames: int, hue_class: np.ndarray):
        self.scratch = Path(scratch)
        self.scratch.mkdir()
        self.hue_class = np.asarray(hue_class, dtype=np.int8).reshape(-1)
        n_squares = len(self.hue_class)
        open_memmap = np.lib.format.open_memmap
        self.centroid = open_memmap(
            self.scratch / "centroid_px.npy", "w+", np.float32, (n_frames, n_squares, 2)
        )
        self.area = open_memmap(self.scratch / "area_px.npy", "w+", np.int32, (n_frames, n_squares))

    def put(self, index: int, area: np.ndarray, centroid: np.ndarray) -> None:
        self.area[index] = area
        self.centroid[index] = np.where(area[:, None] > 0, centroid, 0.0)

    def write(self, path: Path, frame_size: tuple[int, int], config: dict) -> None:
        arrays = {
            "format": np.array(MARKERS_FORMAT),
            "format_version": np.array(MARKERS_FORMAT_VERSION),
            "mirrorfit_version": np.array(__version__),
            "config": np.array(json.dumps(config, sort_keys=True)),
            "centroid_px": self.centroid,
            "area_px": self.area,
            "hue_class": self.hue_class,
            "frame_size": np.asarray(frame_size, dtype=np.int64),
        }
        # Streamed into the zip in chunks (numpy writes non-file targets piecewise).
        with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
            for name, array in arrays.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                    np.lib.format.write_array(fh, np.asarray(array), allow_pickle=False)
        del self.centroid, self.area
        shutil.rmtree(self.scratch)


def read_markers(path: str | Path) -> dict:
    """The arrays of a markers.npz, checked; `config` comes back as a dict."""
    arrays = read_artifact(path, MARKERS_FORMAT, MARKERS_FORMAT_VERSION, "a markers file")
    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise InputError(path, f"markers file lacks {', '.join(missing)}")
    arrays["config"] = json.loads(str(arrays.get("config", "{}")))
    return arrays
