"""Solver parameters shared by the Taichi solver and the numpy reference (SI units)."""

from dataclasses import dataclass

from mirrorfit.errors import ConfigError

ARCHES = ("auto", "cpu", "cuda", "vulkan")  # Taichi backends the solver may run on


@dataclass
class SolverParams:
    gravity: tuple[float, float, float] = (0.0, -9.81, 0.0)  # m/s^2, world Y up
    damping: float = 1.0  # 1/s: velocities lose this fraction per second (exponentially)
    stretch_compliance: float = 0.0  # m/N per edge: 0 = inextensible
    bend_compliance: float = 2.0  # m/N per bending pair: larger bends more easily
    attach_compliance: float = 1e-4  # m/N pulling attached vertices to their joints
    friction: float = 0.4  # Coulomb coefficient against the body
    margin: float = 0.006  # m kept between cloth and capsule surfaces
    pinch_depth: float = 0.004  # m a vertex squeezed between two capsules may stay inside them
    # Capsules of two body parts pressed together yield (like flesh) by up to this fraction of
    # their radius (0 = rigid); the garment's collision body carries it to solvers and metrics.
    contact_yield: float = 0.75
    max_speed: float = 12.0  # m/s velocity clamp
    strain_limit: float = 0.06  # after collisions, no edge stretches beyond this (0 = off)
    # The same limit on compression (0 = off): edges shorter than rest * (1 - this) are
    # lengthened, so the cloth folds (bends) rather than crumples.
    compression_limit: float = 0.06
    strain_limit_passes: int = 8  # sweeps of that limit per substep (at most: see xpbd)
    strain_limit_relaxation: float = 1.8  # over-relaxation of those sweeps (1 = plain)
    # In those sweeps a vertex the collisions just placed moves this much as easily as a free
    # one (1 = alike): the limit draws the free cloth after it instead of back into the body.
    strain_limit_contact_weight: float = 1.0
    recollide: bool = True  # collide again after the strain limit
    recollide_tolerance: float = 0.0105  # m of the margin (and beyond) that second pass forgoes
    # After that second pass, edges still stretched beyond this are limited anyway (up to
    # strain_limit_passes plain sweeps): a few vertices may dip into the body rather than an
    # edge tear where a thin limb slips between two vertices. 0 = off; else >= strain_limit.
    strain_guard: float = 0.08
    # Collide with the body's own skinned mesh (mirrorfit.cloth.body_field) as well as with
    # the capsules, which are inscribed in it: the cloth keeps body_margin off the mesh, and
    # the pass after the strain limit gives up body_tolerance of that.
    body_collider: bool = True
    # Each cloth vertex clear of its own part's mesh also collides with the mesh of a limb that
    # can press against that part (a forearm swept against the torso), not only with the limb's
    # (inscribed) capsules. Off: on slash/dash train clips it cut the vertices inside the
    # forearm but crumpled the cloth there (compression past 10 % in more frames).
    body_limb_chart: bool = False
    body_margin: float = 0.004  # m
    body_tolerance: float = 0.004  # m
    body_grid: float = 0.01  # m between the nodes of the body's signed-distance grid
    # Vertices deeper than this in the body mesh are left to the (soft) capsules: squeezed
    # where two limbs press together, whose skinned meshes overlap.
    body_depth: float = 0.02
    # On a CPU the garment is stepped in this many parts (1 or 2), each on its own thread
    # (the boundary between them after both): 1 is the single-threaded order of every sweep.
    cpu_parts: int = 2
    iterations: int = 1  # constraint sweeps per substep (small steps favour 1)
    collision_passes: int = 2  # push-out passes (overlapping capsules need more than one)

    @property
    def recollide_margin(self) -> float:
        """The margin of the collision pass after the strain limit (negative: inside)."""
        return self.margin - self.recollide_tolerance

    def validate(self) -> None:
        for name in (
            "damping",
            "stretch_compliance",
            "bend_compliance",
            "attach_compliance",
            "friction",
            "margin",
            "recollide_tolerance",
            "body_margin",
            "body_tolerance",
            "body_depth",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"solver.{name} must not be negative, got {getattr(self, name)}")
        if not 0.002 <= self.body_grid <= 0.05:
            raise ConfigError(
                f"solver.body_grid must be within 0.002..0.05 m, got {self.body_grid}"
            )
        if self.max_speed <= 0:
            raise ConfigError(f"solver.max_speed must be positive, got {self.max_speed}")
        if not 0 <= self.strain_limit < 1 or not 0 <= self.strain_limit_passes <= 63:
            raise ConfigError("solver.strain_limit must be in 0..1 and its passes in 0..63")
        if self.cpu_parts not in (1, 2):
            raise ConfigError(f"solver.cpu_parts must be 1 or 2, got {self.cpu_parts}")
        if not 0 <= self.compression_limit < 1:
            raise ConfigError(
                f"solver.compression_limit must be in 0..1, got {self.compression_limit}"
            )
        if not 0 <= self.contact_yield < 1:
            raise ConfigError(
                f"solver.contact_yield must be in 0..1 (exclusive), got {self.contact_yield}"
            )
        if self.strain_guard != 0 and not self.strain_limit <= self.strain_guard < 1:
            raise ConfigError(
                "solver.strain_guard must be 0 (off) or in strain_limit..1, "
                f"got {self.strain_guard}"
            )
        if not 0 < self.strain_limit_contact_weight <= 1:
            raise ConfigError(
                "solver.strain_limit_contact_weight must be in 0..1 (0 excluded), "
                f"got {self.strain_limit_contact_weight}"
            )
        if not 0 < self.strain_limit_relaxation < 2:
            raise ConfigError("solver.strain_limit_relaxation must be in 0..2 (exclusive)")
        if self.iterations < 1 or self.collision_passes < 1:
            raise ConfigError("solver.iterations and solver.collision_passes must be at least 1")
