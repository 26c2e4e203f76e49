import cv2
import numpy as np
import pytest
from cli_helpers import one_error_line
from click.testing import CliRunner
from test_train_rvm import make_clip

from cli.main import main
from mirrorfit.io.features import read_features
from mirrorfit.io.masks import write_mask
from mirrorfit.io.rvm_model import load_pose_model

skin_module = pytest.importorskip("mirrorfit.describe.skin")

SKIN_RGB = (224, 172, 140)
SUIT_RGB = (60, 160, 40)


def paint_frames(folder, features_path, skin_folder):
    """Frames of a green suit inside each box with a skin-coloured patch at its top (the head),
    and skin masks marking the patch."""
    features = read_features(features_path)
    width, height = features.frame_size
    folder.mkdir()
    skin_folder.mkdir()
    for i in range(features.n_frames):
        rgb = np.full((height, width, 3), (120, 110, 100), np.uint8)
        skin = np.zeros((height, width), np.uint8)
        if features.has_person[i]:
            x0, y0, w, h = (int(v) for v in features.box[i])
            rgb[y0 : y0 + h, x0 : x0 + w] = SUIT_RGB
            rgb[y0 : y0 + h // 8, x0 + w // 3 : x0 + 2 * w // 3] = SKIN_RGB
            skin[y0 : y0 + h // 8, x0 + w // 3 : x0 + 2 * w // 3] = 255
        cv2.imwrite(str(folder / f"{i:06d}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        write_mask(skin_folder, i, skin)


def test_train_rvm_trains_the_skin_classifier_from_video_and_skin_masks(tmp_path):
    clip = make_clip(tmp_path / "a", seed=4, eye=[60, 120, 420], n_frames=40)
    frames, skin = tmp_path / "frames", tmp_path / "skin"
    paint_frames(frames, tmp_path / "a" / "features.npz", skin)
    out = tmp_path / "rvm.npz"
    args = ["train-rvm", *clip, "--out", str(out), "--basis", "30", "-q"]
    result = CliRunner().invoke(main, [*args, "--video", str(frames), "--skin-masks", str(skin)])
    assert result.exit_code == 0, result.output
    model = load_pose_model(out)
    assert isinstance(model.skin, skin_module.SkinClassifier)
    is_skin = model.skin.predict(np.array([SKIN_RGB, SUIT_RGB], np.uint8))
    assert bool(is_skin[0]) and not bool(is_skin[1])
    line = one_error_line(CliRunner().invoke(main, [*args, "--video", str(frames)]))
    assert "--skin-masks" in line
