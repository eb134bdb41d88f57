"""The 16 canonical joints (team notes order) and the bones joining them, plus 2-D projection for drawing.

Positions are metres, y up (as in datasets_tools/skeleton.h and the trace files).
"""

from __future__ import annotations

import numpy as np

JOINTS = ("root", "chest", "neck", "head", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow",
          "r_wrist", "l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle")

EDGES = (("root", "chest"), ("chest", "neck"), ("neck", "head"),
         ("chest", "l_shoulder"), ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"),
         ("chest", "r_shoulder"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"),
         ("root", "l_hip"), ("l_hip", "l_knee"), ("l_knee", "l_ankle"),
         ("root", "r_hip"), ("r_hip", "r_knee"), ("r_knee", "r_ankle"))

LEFT = {j for j in JOINTS if j.startswith("l_")}


def edge_indices(joints) -> list[tuple[int, int]]:
    """Bones as index pairs into `joints` (a trace's joint list); raises ValueError naming missing joints."""
    joints = list(joints)
    missing = [j for j in JOINTS if j not in joints]
    if missing:
        raise ValueError(f"trace lacks canonical joints {missing}")
    return [(joints.index(a), joints.index(b)) for a, b in EDGES]


def view_axis(frames: np.ndarray, root: int) -> np.ndarray:
    """Unit ground-plane (x, z) direction along which the root travels most (principal axis of the root
    path); +x when the root barely moves. frames: (T, J, 3) metres. Used as the horizontal screen axis of a
    side view so a fall across the screen is visible."""
    path = frames[:, root, [0, 2]]
    path = path - path.mean(axis=0)
    if float(np.abs(path).max(initial=0.0)) < 1e-3:
        return np.array([1.0, 0.0])
    _, _, vt = np.linalg.svd(path, full_matrices=False)
    axis = vt[0]
    return axis if axis[0] >= 0 else -axis


OBLIQUE = 0.35   # share of the across-axis coordinate mixed into the horizontal, so left and right separate


def project(frames: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(T, J, 3) -> (T, J, 2) oblique side view: (position along `axis` + OBLIQUE * position across it,
    height). Heights are kept exactly, so the ground stays at 0."""
    along = frames[..., 0] * axis[0] + frames[..., 2] * axis[1]
    across = -frames[..., 0] * axis[1] + frames[..., 2] * axis[0]
    return np.stack([along + OBLIQUE * across, frames[..., 1]], axis=-1)
