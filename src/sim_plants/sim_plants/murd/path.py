"""The default 3-D reference path of the mu-RD surrogate (the paper's Fig. 3 path has no numbers).

A woodpile lattice: layer 0 is a serpentine raster of lines along X, layer 1 a serpentine along
Y over the same square, with a Z step between layers (extraction §6 item 16). Every straight
move starts and ends at rest with cosine-blended acceleration ramps, so the path has many
acceleration / deceleration points; a pause follows every corner.
"""

from __future__ import annotations

import math

import numpy as np


def lattice_waypoints(lines: int, spacing: float, layers: int, layer_height: float) -> np.ndarray:
    """Corner points (K x 3) [m] of the layered lattice, starting at the origin."""
    side = (lines - 1) * spacing
    points = [np.zeros(3)]
    for layer in range(layers):
        z = layer * layer_height
        if layer > 0:
            points.append(np.r_[points[-1][:2], z])  # Z step in place
        along_x = layer % 2 == 0
        a, b = points[-1][:2] if along_x else points[-1][1::-1]  # (along, across) of the start corner
        direction = 1.0 if b < side / 2 else -1.0
        for i in range(lines):
            if i > 0:
                b = b + direction * spacing
                points.append(_xyz(a, b, z, along_x))
            a = side - a
            points.append(_xyz(a, b, z, along_x))
    return np.array(points)


def _xyz(along: float, across: float, z: float, along_x: bool) -> np.ndarray:
    return np.array([along, across, z] if along_x else [across, along, z])


def move_profile(distance: float, speed: float, accel_time: float, sample_time: float) -> np.ndarray:
    """Normalised position s(t) in (0, 1] of one move, one value per sample after its start.

    Velocity: cosine ramp V (1 - cos(pi t / t_a)) / 2 up, cruise at V, mirrored ramp down; moves too short
    to reach ``speed`` use V = distance / t_a (no cruise). Ends exactly at rest at s = 1.
    """
    v = min(speed, distance / accel_time)
    cruise = distance / v - accel_time
    duration = 2 * accel_time + cruise
    t = np.minimum(np.arange(1, math.ceil(duration / sample_time) + 1) * sample_time, duration)
    ta = accel_time
    t_up = np.minimum(t, ta)
    t_down = np.clip(t - ta - cruise, 0.0, ta)
    s = 0.5 * (t_up - ta / np.pi * np.sin(np.pi * t_up / ta)) + np.clip(t - ta, 0.0, cruise) \
        + 0.5 * (t_down + ta / np.pi * np.sin(np.pi * t_down / ta))
    return v * s / distance


def reference_path(params: dict, sample_time: float) -> np.ndarray:
    """Sampled path (N x 3) [m] at ``sample_time`` from the ``path`` block of params.yaml."""
    corners = lattice_waypoints(params["lines"], params["spacing"], params["layers"], params["layer_height"])
    hold = lambda p, seconds: np.repeat(p[None, :], max(1, round(seconds / sample_time)), axis=0)  # noqa: E731
    pieces = [hold(corners[0], params["lead_in"])]
    for a, b in zip(corners[:-1], corners[1:]):
        dist = float(np.linalg.norm(b - a))
        s = move_profile(dist, params["speed"], params["accel_time"], sample_time)
        pieces.append(a[None, :] + s[:, None] * (b - a)[None, :])
        pieces.append(hold(b, params["pause"]))
    pieces.append(hold(corners[-1], params["lead_in"]))
    return np.concatenate(pieces, axis=0)
