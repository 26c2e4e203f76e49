"""The regression target of paper section 3.2: a pose as one vector per frame.

[u_rel, v_rel, depth_m, then per regressed joint sin a1, cos a1, sin a2, cos a2, sin a3, cos a3]
where (u_rel, v_rel) is the root joint's projection relative to the silhouette box,
depth_m its depth along the optical axis in metres and a1..a3 the joint's Euler angles
in its own channel order. Sines and cosines wrap smoothly where angles jump by 360.

With camera_relative (the default), the topmost regressed joint's angles are those of its
rotation as the camera sees it: its world rotation premultiplied by the camera's rotation
(in a y-up, z-toward-the-viewer frame, so an upright subject keeps the world's Euler form).
Like the image position and depth, that is what the pixels show, so a model trained through
one camera decodes through another: `decode` turns the rotation back through the camera it
is given. The joint's parent (all above it is constant) is taken as in the training motion.
"""

import numpy as np

from mirrorfit.errors import ConfigError
from mirrorfit.io.camera import Camera
from mirrorfit.skeleton.kinematics import forward_kinematics
from mirrorfit.skeleton.model import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton
from mirrorfit.skeleton.rotations import euler_to_matrix, matrix_to_euler

CONSTANT_DEG = 1e-6  # a channel that moves less than this over the training motion is constant


class NotFittedError(ValueError, AttributeError):
    """The encoder was used before `fit`."""


class PoseEncoder:
    """Motion <-> pose vectors, learnt from a training motion (scikit-learn style).

    root: name of the joint whose image position and depth the vector holds; default:
    the topmost joint whose channels vary over the training motion.

    After `fit`: regressed_joints_ (names, in joint order, of joints with moving
    rotation channels), root_joint_ (name), carried_values_ ((n_channels,) first frame
    of the training motion, the source of every value the vector does not hold),
    carried_channels_ ((n_channels,) bool, True where decode copies carried_values_),
    n_features_ (vector length: 3 + 2 per rotation channel of a regressed joint, i.e.
    3 + 6 * len(regressed_joints_) for three-axis joints), skeleton_ and
    camera_relative_ (True when the top regressed joint's rotation is taken relative to the
    camera: camera_relative was asked for and that joint has three rotation channels).
    """

    def __init__(self, *, root: str | None = None, camera_relative: bool = True):
        self.root = root
        self.camera_relative = camera_relative

    # --- fitting ---------------------------------------------------------

    def fit(self, motion: Motion) -> "PoseEncoder":
        skeleton = motion.skeleton
        if motion.n_frames == 0:
            raise ValueError("cannot fit a pose encoder on a motion with no frames")
        moving = np.ptp(motion.values, axis=0) > CONSTANT_DEG
        starts = skeleton.channel_start()
        is_rotation = np.array(
            [c in ROTATION_CHANNELS for chans in skeleton.channels for c in chans], dtype=bool
        )

        def joint_columns(j: int) -> np.ndarray:
            return np.arange(starts[j], starts[j] + len(skeleton.channels[j]))

        regressed = [
            j for j in range(skeleton.n_joints) if np.any((moving & is_rotation)[joint_columns(j)])
        ]
        root = self._choose_root(skeleton, moving, joint_columns)
        mover = _placing_joint(skeleton, root)

        angle_columns = np.concatenate(
            [joint_columns(j)[is_rotation[joint_columns(j)]] for j in regressed]
            + [np.zeros(0, dtype=np.int64)]
        ).astype(np.int64)
        mover_columns = np.array(
            [starts[mover] + skeleton.channels[mover].index(c) for c in POSITION_CHANNELS]
        )
        carried = np.ones(skeleton.n_channels, dtype=bool)
        carried[angle_columns] = False
        carried[mover_columns] = False

        self.skeleton_ = skeleton
        self.regressed_joints_ = [skeleton.names[j] for j in regressed]
        self.root_joint_ = skeleton.names[root]
        self.carried_values_ = motion.values[0].copy()
        self.carried_channels_ = carried
        self.n_features_ = 3 + 2 * len(angle_columns)
        self._root = root
        self._mover = mover
        self._angle_columns = angle_columns
        self._mover_columns = mover_columns
        self._fit_camera_relative(skeleton, regressed, is_rotation, joint_columns)
        return self

    def _fit_camera_relative(self, skeleton, regressed, is_rotation, joint_columns) -> None:
        """The top regressed joint, its angle slots in the vector and its parent's (constant)
        world rotation."""
        self.camera_relative_ = False
        if not (self.camera_relative and regressed):
            return
        depth = _depths(skeleton)
        top = min(regressed, key=lambda j: (depth[j], j))
        columns = joint_columns(top)[is_rotation[joint_columns(top)]]
        if len(columns) != 3:
            return
        slots = np.searchsorted(self._angle_columns, columns)
        parent = skeleton.parents[top]
        _, world_rot = forward_kinematics(skeleton, self.carried_values_[None])
        self._top = top
        self._top_slots = slots  # positions among the vector's angles, in channel order
        self._top_order = skeleton.rotation_order(top)
        self._top_parent_rot = world_rot[0, parent] if parent >= 0 else np.eye(3)
        self.camera_relative_ = True

    def _camera_frame(self, camera: Camera) -> np.ndarray:
        """World -> a camera frame with y up and z toward the viewer (OpenCV's y and z flipped)."""
        return np.diag([1.0, -1.0, -1.0]) @ camera.R

    def _turn_top(self, angles_deg: np.ndarray, turn: np.ndarray) -> np.ndarray:
        """The top joint's Euler angles (F, 3) after premultiplying its world rotation by `turn`."""
        parent = self._top_parent_rot
        local = euler_to_matrix(self._top_order, angles_deg)
        turned = parent.T @ turn @ parent @ local
        return matrix_to_euler(turned, self._top_order)

    def _choose_root(self, skeleton: Skeleton, moving: np.ndarray, joint_columns) -> int:
        if self.root is not None:
            if self.root not in skeleton.names:
                raise ConfigError(f"pose root {self.root!r} is not a joint of the skeleton")
            return skeleton.index(self.root)
        depth = _depths(skeleton)
        candidates = [j for j in range(skeleton.n_joints) if np.any(moving[joint_columns(j)])]
        if not candidates:  # a still motion: the hierarchy's first root
            return int(np.flatnonzero(skeleton.parents < 0)[0])
        return min(candidates, key=lambda j: (depth[j], j))

    def _check_fitted(self) -> None:
        if not hasattr(self, "skeleton_"):
            raise NotFittedError("this PoseEncoder is not fitted yet: call fit(motion) first")

    # --- encoding --------------------------------------------------------

    def encode(self, motion: Motion, camera: Camera, boxes: np.ndarray) -> np.ndarray:
        """Pose vectors (F, n_features_) of a motion seen through `camera`.

        boxes: (F, 4) silhouette boxes (x0, y0, width, height) in pixels.
        """
        self._check_fitted()
        self._check_skeleton(motion.skeleton)
        boxes = _check_boxes(boxes, motion.n_frames)
        world_pos, _ = forward_kinematics(motion.skeleton, motion.values)
        pixels, depth = camera.project(world_pos[:, self._root])
        vectors = np.empty((motion.n_frames, self.n_features_))
        vectors[:, 0] = (pixels[:, 0] - boxes[:, 0]) / boxes[:, 2]
        vectors[:, 1] = (pixels[:, 1] - boxes[:, 1]) / boxes[:, 3]
        vectors[:, 2] = depth * camera.world_unit_m
        angles_deg = motion.values[:, self._angle_columns]
        if self.camera_relative_:
            angles_deg = angles_deg.copy()
            top = self._top_slots
            angles_deg[:, top] = self._turn_top(angles_deg[:, top], self._camera_frame(camera))
        angles = np.radians(angles_deg)
        vectors[:, 3::2] = np.sin(angles)
        vectors[:, 4::2] = np.cos(angles)
        return vectors

    def decode(
        self, vectors: np.ndarray, camera: Camera, boxes: np.ndarray, frame_time: float
    ) -> Motion:
        """The motion that pose vectors (F, n_features_) describe, seen through `camera`."""
        self._check_fitted()
        vectors = np.asarray(vectors, dtype=np.float64)
        if vectors.ndim != 2 or vectors.shape[1] != self.n_features_:
            raise ValueError(
                f"pose vectors must be (frames, {self.n_features_}), not {vectors.shape}"
            )
        n_frames = vectors.shape[0]
        boxes = _check_boxes(boxes, n_frames)
        skeleton = self.skeleton_
        values = np.tile(self.carried_values_, (n_frames, 1))
        # atan2 ignores the pair's length, which renormalises regressed (sin, cos) pairs.
        angles = np.degrees(np.arctan2(vectors[:, 3::2], vectors[:, 4::2]))
        if self.camera_relative_:
            top = self._top_slots
            angles[:, top] = self._turn_top(angles[:, top], self._camera_frame(camera).T)
        values[:, self._angle_columns] = np.degrees(np.unwrap(np.radians(angles), axis=0))

        pixels = np.stack(
            [
                boxes[:, 0] + vectors[:, 0] * boxes[:, 2],
                boxes[:, 1] + vectors[:, 1] * boxes[:, 3],
            ],
            axis=1,
        )
        depth = vectors[:, 2] / camera.world_unit_m
        target = camera.unproject(undistort_pixels(camera, pixels), depth)

        # Moving the placing joint's translation by parent_rot^T @ delta moves it, and the
        # root below it, by delta in the world (rotations do not depend on it).
        world_pos, world_rot = forward_kinematics(skeleton, values)
        delta = target - world_pos[:, self._root]
        parent = skeleton.parents[self._mover]
        if parent >= 0:
            delta = np.einsum("fba,fb->fa", world_rot[:, parent], delta)
        values[:, self._mover_columns] += delta
        return Motion(skeleton, values, frame_time)

    def _check_skeleton(self, skeleton: Skeleton) -> None:
        if skeleton.names != self.skeleton_.names or skeleton.channels != self.skeleton_.channels:
            raise ValueError("the motion's skeleton is not the one this PoseEncoder was fitted on")

    # --- persistence -----------------------------------------------------

    def to_dict(self) -> dict:
        """Plain lists and numbers (JSON-ready) that `from_dict` turns back into this encoder."""
        self._check_fitted()
        sk = self.skeleton_
        return {
            "root": self.root,
            "camera_relative": self.camera_relative,
            "skeleton": {
                "names": list(sk.names),
                "parents": sk.parents.tolist(),
                "offsets": sk.offsets.tolist(),
                "channels": [list(c) for c in sk.channels],
                "end_sites": {str(j): v.tolist() for j, v in sk.end_sites.items()},
            },
            "regressed_joints": list(self.regressed_joints_),
            "root_joint": self.root_joint_,
            "carried_values": self.carried_values_.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "PoseEncoder":
        sk = data["skeleton"]
        skeleton = Skeleton(
            sk["names"],
            sk["parents"],
            sk["offsets"],
            sk["channels"],
            {int(j): v for j, v in sk["end_sites"].items()},
        )
        # Refit on a two-frame motion whose moving channels are exactly the regressed ones.
        still = np.asarray(data["carried_values"], dtype=np.float64)
        moved = still.copy()
        starts = skeleton.channel_start()
        for name in data["regressed_joints"]:
            j = skeleton.index(name)
            for i, c in enumerate(skeleton.channels[j]):
                if c in ROTATION_CHANNELS:
                    moved[starts[j] + i] += 1.0
        # An encoder saved before camera_relative existed encoded world rotations.
        relative = bool(data.get("camera_relative", False))
        encoder = cls(root=data["root_joint"], camera_relative=relative)
        encoder.fit(Motion(skeleton, [still, moved], 1.0))
        encoder.root = data["root"]
        return encoder


def _depths(skeleton: Skeleton) -> np.ndarray:
    depth = np.zeros(skeleton.n_joints, dtype=np.int64)
    for j, parent in enumerate(skeleton.parents):
        if parent >= 0:
            depth[j] = depth[parent] + 1
    return depth


def _placing_joint(skeleton: Skeleton, root: int) -> int:
    """The root itself or its nearest ancestor with all three position channels."""
    joint = root
    while joint >= 0:
        if all(c in skeleton.channels[joint] for c in POSITION_CHANNELS):
            return joint
        joint = int(skeleton.parents[joint])
    raise ConfigError(
        f"pose root {skeleton.names[root]!r} cannot be placed: neither it nor a joint above it "
        "has Xposition, Yposition and Zposition channels"
    )


def _check_boxes(boxes: np.ndarray, n_frames: int) -> np.ndarray:
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.shape != (n_frames, 4):
        raise ValueError(f"boxes must be ({n_frames}, 4): x0, y0, width, height; not {boxes.shape}")
    if np.any(boxes[:, 2:] <= 0):
        raise ValueError("silhouette boxes need a positive width and height")
    return boxes


def undistort_pixels(camera: Camera, pixels: np.ndarray, iterations: int = 50) -> np.ndarray:
    """Pixels as an ideal pinhole would see them: inverts the lens distortion of
    `camera.project` by fixed-point iteration (as OpenCV does), vectorised over points.
    """
    pixels = np.asarray(pixels, dtype=np.float64)
    if not np.any(camera.dist):
        return pixels
    k1, k2, p1, p2, k3 = camera.dist
    K = camera.K
    yd = (pixels[..., 1] - K[1, 2]) / K[1, 1]
    xd = (pixels[..., 0] - K[0, 2] - K[0, 1] * yd) / K[0, 0]
    x, y = xd.copy(), yd.copy()
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2**3
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x, y = (xd - dx) / radial, (yd - dy) / radial
    u = K[0, 0] * x + K[0, 1] * y + K[0, 2]
    v = K[1, 1] * y + K[1, 2]
    return np.stack([u, v], axis=-1)
