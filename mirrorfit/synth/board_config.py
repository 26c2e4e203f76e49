"""Settings of `synth --calibration-board`: the board's path (its look is the person clips')."""

from dataclasses import dataclass

from mirrorfit.errors import ConfigError


@dataclass
class BoardClipConfig:
    """`synth --calibration-board`: the board's path (the look is the person clips')."""

    n_frames: int = 160  # frames in the clip
    floor_frames: int = 8  # frames at the start with the board on the floor (origin frame 0)
    key_every: int = 12  # frames between the key poses of the carried board
    margin_squares: float = 1.0  # white border around the squares, in squares
    fill: tuple[float, float] = (0.35, 0.65)  # carried board's width, share of the image width
    origin_fill: float = 0.3  # board on the floor: its width over the image width, seen head-on
    max_elevation_deg: float = 60.0  # the camera looks down on the floor board at most this
    min_tilt_deg: float = 15.0  # carried board: tilt away from facing the camera
    max_tilt_deg: float = 45.0
    max_roll_deg: float = 25.0  # in-plane turn of the carried board

    def validate(self) -> None:
        if not (10 <= self.n_frames <= 100000 and 1 <= self.floor_frames < self.n_frames):
            raise ConfigError("synth.board: need 10 <= n_frames and 1 <= floor_frames < n_frames")
        if self.key_every < 2 or self.margin_squares < 0.25:
            raise ConfigError("synth.board: key_every must be >= 2 and margin_squares >= 0.25")
        if not 0.05 <= self.fill[0] <= self.fill[1] <= 0.95 or not 0.02 <= self.origin_fill <= 1:
            raise ConfigError("synth.board: fill must be within 0.05..0.95, origin_fill 0.02..1")
        if not 0 <= self.min_tilt_deg <= self.max_tilt_deg <= 70 or self.max_roll_deg < 0:
            raise ConfigError("synth.board: need 0 <= min_tilt_deg <= max_tilt_deg <= 70")
        if not 5 <= self.max_elevation_deg <= 89:
            raise ConfigError("synth.board.max_elevation_deg: must be within 5..89")
