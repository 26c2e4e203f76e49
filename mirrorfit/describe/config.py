"""`describe`'s config: person test, markers, HOG, contour and skin blobs."""

from dataclasses import dataclass, field

from mirrorfit.describe.hog import HogConfig
from mirrorfit.describe.skin import SkinConfig
from mirrorfit.errors import ConfigError
from mirrorfit.markers import MarkerConfig


@dataclass
class PersonConfig:
    """When a mask holds a person, and which of its parts count."""

    min_area_fraction: float = 0.001  # of the frame: a smaller silhouette is no person
    min_area_px: int = 50  # and never fewer pixels than this
    keep_fraction: float = 0.02  # mask components smaller than this share of the largest
    # are stray (segmentation noise) and stay out of the box

    def validate(self) -> None:
        if not 0 <= self.min_area_fraction < 1 or self.min_area_px < 1:
            raise ConfigError("person.min_area_fraction must be within [0, 1), min_area_px >= 1")
        if not 0 <= self.keep_fraction <= 1:
            raise ConfigError("person.keep_fraction must be within [0, 1]")


@dataclass
class DescribeConfig:
    contour_points: int = 100  # samples along the silhouette's outer contour
    mask_threads: int = 2  # threads reading mask PNGs ahead of the frames
    person: PersonConfig = field(default_factory=PersonConfig)
    markers: MarkerConfig = field(default_factory=MarkerConfig)
    hog: HogConfig = field(default_factory=HogConfig)
    skin: SkinConfig = field(default_factory=SkinConfig)

    def validate(self) -> None:
        if not 3 <= self.contour_points <= 10000:
            raise ConfigError("contour_points must be within 3..10000")
        if not 1 <= self.mask_threads <= 16:
            raise ConfigError("mask_threads must be within 1..16")
        for table in (self.person, self.markers, self.hog, self.skin):
            table.validate()
