"""The comparison as text (a table for stdout) and as a JSON-ready dict."""

from mirrorfit.evaluate.compare import PoseComparison


def _row(cells: list[str], widths: list[int]) -> str:
    return "  ".join(
        c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
    )


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    return [_row(header, widths), _row(["-" * w for w in widths], widths)] + [
        _row(r, widths) for r in rows
    ]


def format_table(labels: list[str], comparisons: list[PoseComparison], n_frames: int) -> str:
    """Per joint: Euler and geodesic error per prediction; then positions; then the means."""
    first = comparisons[0]
    header = ["joint"] + [f"{label} {kind}" for label in labels for kind in ("euler", "geod")]
    rows = []
    for i, joint in enumerate(first.joints):
        mark = "" if first.regressed[i] else " (still)"
        cells = [joint + mark]
        for comparison in comparisons:
            k = comparison.joints.index(joint) if joint in comparison.joints else None
            cells += (
                ["-", "-"]
                if k is None
                else [f"{comparison.euler_deg[k]:.2f}", f"{comparison.geodesic_deg[k]:.2f}"]
            )
        rows.append(cells)
    lines = [f"angular error per joint, degrees ({n_frames} frames)", *_table(header, rows), ""]

    header = ["position (mm)"] + [f"{label} {kind}" for label in labels for kind in ("mpjpe", "pa")]
    rows = []
    for k, label in enumerate(first.position_labels):
        cells = [f"{label} ({first.position_joints[k]})"]
        for comparison in comparisons:
            cells += [f"{comparison.mpjpe_mm[k]:.1f}", f"{comparison.pa_mpjpe_mm[k]:.1f}"]
        rows.append(cells)
    lines += [*_table(header, rows), ""]

    header = [
        "prediction",
        "mean angular (deg)",
        "mean geodesic (deg)",
        "MPJPE (mm)",
        "PA-MPJPE (mm)",
        "root (mm)",
    ]
    rows = [
        [
            label,
            f"{c.mean_angular_deg:.2f}",
            f"{c.mean_geodesic_deg:.2f}",
            f"{c.mean_mpjpe_mm:.1f}",
            f"{c.mean_pa_mpjpe_mm:.1f}",
            f"{c.mean_root_mm:.1f}",
        ]
        for label, c in zip(labels, comparisons, strict=True)
    ]
    lines += _table(header, rows)
    return "\n".join(lines)


def comparison_dict(label: str, path: str, comparison: PoseComparison) -> dict:
    c = comparison
    return {
        "label": label,
        "path": path,
        "mean_angular_error_deg": c.mean_angular_deg,
        "mean_geodesic_error_deg": c.mean_geodesic_deg,
        "mpjpe_mm": c.mean_mpjpe_mm,
        "pa_mpjpe_mm": c.mean_pa_mpjpe_mm,
        "root_error_mm": c.mean_root_mm,
        "joints": {
            name: {
                "euler_deg": float(c.euler_deg[i]),
                "geodesic_deg": float(c.geodesic_deg[i]),
                "regressed": bool(c.regressed[i]),
            }
            for i, name in enumerate(c.joints)
        },
        "positions": {
            label_k: {
                "joint": c.position_joints[k],
                "mpjpe_mm": float(c.mpjpe_mm[k]),
                "pa_mpjpe_mm": float(c.pa_mpjpe_mm[k]),
            }
            for k, label_k in enumerate(c.position_labels)
        },
        "per_frame": {
            "mpjpe_mm": [round(float(v), 3) for v in c.mpjpe_frames_mm],
            "pa_mpjpe_mm": [round(float(v), 3) for v in c.pa_mpjpe_frames_mm],
        },
    }
