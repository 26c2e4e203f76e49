"""A figure like the paper's Figs. 4 and 5: per joint, one bar for each prediction."""

from pathlib import Path

import numpy as np

from mirrorfit.evaluate.compare import PoseComparison


def plot_errors(path: Path, labels: list[str], comparisons: list[PoseComparison]) -> None:
    """Write a PNG: Euler-angle error per regressed joint, then PA-MPJPE per limb joint."""
    import matplotlib

    matplotlib.use("Agg")  # no display: the figure only goes to a file
    import matplotlib.pyplot as plt

    first = comparisons[0]
    joints = [j for j, moving in zip(first.joints, first.regressed, strict=True) if moving]
    n = len(comparisons)
    width = 0.8 / n
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(max(8.0, 0.5 * len(joints) + 2), 7.5))
    x = np.arange(len(joints))
    for i, (label, c) in enumerate(zip(labels, comparisons, strict=True)):
        values = [c.euler_deg[c.joints.index(j)] if j in c.joints else np.nan for j in joints]
        top.bar(x + (i - (n - 1) / 2) * width, values, width, label=label)
    top.set_xticks(x, joints, rotation=60, ha="right", fontsize=8)
    top.set_ylabel("mean abs. Euler error (deg)")
    top.set_title("angular error per joint")
    top.legend(fontsize=8)

    x = np.arange(len(first.position_labels))
    for i, (label, c) in enumerate(zip(labels, comparisons, strict=True)):
        bottom.bar(x + (i - (n - 1) / 2) * width, c.pa_mpjpe_mm, width, label=label)
    bottom.set_xticks(x, first.position_labels, rotation=60, ha="right", fontsize=8)
    bottom.set_ylabel("PA-MPJPE (mm)")
    bottom.set_title("position error per joint (similarity Procrustes per frame)")
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
