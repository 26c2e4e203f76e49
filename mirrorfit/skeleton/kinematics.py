"""Forward kinematics and channel <-> rotation conversion, vectorised over frames."""

import numpy as np

from mirrorfit.skeleton.model import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton
from mirrorfit.skeleton.rotations import euler_to_matrix, matrix_to_euler


def joint_channels(skeleton: Skeleton, values: np.ndarray, joint: int):
    """(translation (F,3) or None, euler degrees (F,k), order string) of one joint."""
    start = skeleton.channel_start()[joint]
    names = skeleton.channels[joint]
    block = values[:, start : start + len(names)]
    translation = None
    pos_cols = [i for i, c in enumerate(names) if c in POSITION_CHANNELS]
    if pos_cols:
        translation = np.tile(skeleton.offsets[joint], (values.shape[0], 1))
        for i in pos_cols:
            translation[:, POSITION_CHANNELS.index(names[i])] = block[:, i]
    rot_cols = [i for i, c in enumerate(names) if c in ROTATION_CHANNELS]
    order = "".join(names[i][0].upper() for i in rot_cols)
    return translation, block[:, rot_cols], order


def local_rotations(skeleton: Skeleton, values: np.ndarray) -> np.ndarray:
    """Local rotation matrices (F, J, 3, 3) from the channels (intrinsic, in channel order)."""
    values = np.atleast_2d(values)
    n_frames = values.shape[0]
    rot = np.tile(np.eye(3), (n_frames, skeleton.n_joints, 1, 1))
    for j in range(skeleton.n_joints):
        _, angles, order = joint_channels(skeleton, values, j)
        if order:
            rot[:, j] = euler_to_matrix(order, angles)
    return rot


def local_translations(skeleton: Skeleton, values: np.ndarray) -> np.ndarray:
    """Local translations (F, J, 3): position channels replace the offset where present."""
    values = np.atleast_2d(values)
    trans = np.tile(skeleton.offsets, (values.shape[0], 1, 1))
    for j in range(skeleton.n_joints):
        translation, _, _ = joint_channels(skeleton, values, j)
        if translation is not None:
            trans[:, j] = translation
    return trans


def forward_kinematics(
    skeleton: Skeleton, values: np.ndarray, local_rot: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """World joint positions (F, J, 3) and rotations (F, J, 3, 3) for every frame."""
    values = np.atleast_2d(values)
    if local_rot is None:
        local_rot = local_rotations(skeleton, values)
    local_pos = local_translations(skeleton, values)
    world_rot = np.empty_like(local_rot)
    world_pos = np.empty_like(local_pos)
    for j, parent in enumerate(skeleton.parents):
        if parent < 0:
            world_rot[:, j] = local_rot[:, j]
            world_pos[:, j] = local_pos[:, j]
        else:
            world_rot[:, j] = world_rot[:, parent] @ local_rot[:, j]
            world_pos[:, j] = world_pos[:, parent] + np.einsum(
                "fab,fb->fa", world_rot[:, parent], local_pos[:, j]
            )
    return world_pos, world_rot


def end_site_positions(
    skeleton: Skeleton, world_pos: np.ndarray, world_rot: np.ndarray
) -> dict[int, np.ndarray]:
    """World positions (F, 3) of each joint's End Site."""
    return {
        j: world_pos[:, j] + world_rot[:, j] @ offset for j, offset in skeleton.end_sites.items()
    }


def set_rotations(skeleton: Skeleton, values: np.ndarray, local_rot: np.ndarray) -> np.ndarray:
    """Channel values with each joint's rotation channels replaced by `local_rot` (F, J, 3, 3).

    Euler angles are unwrapped over time so a motion stays continuous.
    """
    out = np.array(values, dtype=np.float64, copy=True)
    starts = skeleton.channel_start()
    for j in range(skeleton.n_joints):
        names = skeleton.channels[j]
        rot_cols = [starts[j] + i for i, c in enumerate(names) if c in ROTATION_CHANNELS]
        if not rot_cols:
            continue
        order = skeleton.rotation_order(j)
        if len(order) < 3:
            # Fewer than three rotation channels can only hold rotations about those axes.
            full = matrix_to_euler(
                local_rot[:, j], order + "".join(a for a in "XYZ" if a not in order)
            )[:, : len(order)]
        else:
            full = matrix_to_euler(local_rot[:, j], order)
        out[:, rot_cols] = np.degrees(np.unwrap(np.radians(full), axis=0))
    return out


def motion_positions(motion: Motion) -> np.ndarray:
    """World joint positions (F, J, 3) of a motion."""
    return forward_kinematics(motion.skeleton, motion.values)[0]
