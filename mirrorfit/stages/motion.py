"""`motion`: write a built-in procedural motion as BVH."""

from dataclasses import dataclass
from pathlib import Path

from mirrorfit.errors import ConfigError
from mirrorfit.io.bvh import write_bvh
from mirrorfit.skeleton.procedural import KINDS, generate


@dataclass
class MotionConfig:
    kind: str = "babble"  # one of KINDS
    frames: int = 300  # frames at 30 fps
    seed: int = 0

    def validate(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"unknown motion kind {self.kind!r} (known: {', '.join(KINDS)})")
        if self.frames < 1:
            raise ConfigError(f"frames must be at least 1, got {self.frames}")


def run(out: str | Path, config: MotionConfig) -> Path:
    config.validate()
    motion = generate(config.kind, config.frames, config.seed)
    write_bvh(out, motion)
    return Path(out)
