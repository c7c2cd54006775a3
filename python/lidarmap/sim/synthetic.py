"""Small synthetic scenes for examples, tests and benchmarks.

A room of line segments seen by an ideal 360 degree range sensor, vectorised in NumPy.
(The virtual robot in :mod:`lidarmap.sim` models the real sensors; this is the plain
geometry the core's tests and benchmarks need.)
"""

from __future__ import annotations

import numpy as np

from ..core.se2 import compose

__all__ = ["room_segments", "cast_rays", "scan", "scan_sequence"]


def room_segments(radius: float = 1.0) -> np.ndarray:
    """Segments (K, 4) [x0, y0, x1, y1] in metres of a room about ``2 * radius`` across
    with a nook and a box, so that a scan constrains x, y and heading."""
    r = radius
    poly = np.array(
        [[-r, -0.7 * r], [r, -0.7 * r], [r, 0.25 * r], [0.75 * r, 0.25 * r], [0.75 * r, 0.7 * r], [-r, 0.7 * r]]
    )
    segs = [np.r_[poly[i], poly[(i + 1) % len(poly)]] for i in range(len(poly))]
    c, h = np.array([-0.4 * r, 0.15 * r]), 0.08 * r
    box = c + h * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    segs += [np.r_[box[i], box[(i + 1) % 4]] for i in range(4)]
    return np.array(segs)


def cast_rays(segments: np.ndarray, origin, bearings: np.ndarray) -> np.ndarray:
    """Distance (m) from ``origin`` (x, y) along each world bearing (rad) to the nearest
    segment; inf where a ray hits nothing."""
    o = np.asarray(origin, dtype=float)
    d = np.stack([np.cos(bearings), np.sin(bearings)], axis=1)[:, None, :]  # (N, 1, 2)
    a, e = segments[None, :, :2], (segments[:, 2:] - segments[:, :2])[None]  # (1, K, 2)
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    w = a - o
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
    ok = (np.abs(den) > 1e-15) & (t > 0) & (u >= 0) & (u <= 1)
    return np.where(ok, t, np.inf).min(axis=1)


def scan(pose, *, n: int = 600, noise: float = 0.0, phase: float = 0.0, segments=None, rng=None) -> np.ndarray:
    """Points (M, 2) in the sensor frame of ``pose`` (x, y, theta): ``n`` beams over 360
    degrees starting at ``phase`` rad, Gaussian range noise of ``noise`` m."""
    segs = room_segments() if segments is None else np.asarray(segments, dtype=float)
    rng = np.random.default_rng() if rng is None else rng
    x, y, th = np.asarray(pose, dtype=float)
    a = phase + 2.0 * np.pi * np.arange(n) / n
    r = cast_rays(segs, (x, y), th + a)
    keep = np.isfinite(r)
    r, a = r[keep], a[keep]
    if noise > 0:
        r = r + rng.normal(0.0, noise, r.shape)
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def scan_sequence(
    n_pairs: int, *, n: int = 600, noise: float = 0.01, step=(0.005, 0.03), turn_deg=(0.5, 5.0), seed: int = 0
):
    """A robot wandering in the room: ``n_pairs + 1`` scans and the true relative motions.

    Each step moves 5-30 mm and turns 0.5-5 degrees (random sign) by default. Returns
    ``(scans, motions)`` where ``motions[k]`` (x, y, theta) maps scan k+1 into scan k's
    frame, i.e. what ``icp(scans[k+1], scans[k])`` should find.
    """
    rng = np.random.default_rng(seed)
    pose = np.array([0.0, 0.0, 0.0])
    scans, motions = [scan(pose, n=n, noise=noise, phase=rng.uniform(0, 0.01), rng=rng)], []
    for _ in range(n_pairs):
        d = rng.uniform(*step)
        heading = rng.uniform(-np.pi, np.pi)
        dth = np.deg2rad(rng.uniform(*turn_deg)) * rng.choice([-1.0, 1.0])
        m = np.array([d * np.cos(heading), d * np.sin(heading), dth])
        nxt = compose(pose, m)
        if np.hypot(nxt[0], nxt[1]) > 0.4:  # stay well inside the room
            m[:2] *= -1.0
            nxt = compose(pose, m)
        pose = nxt
        motions.append(m)
        scans.append(scan(pose, n=n, noise=noise, phase=rng.uniform(0, 0.01), rng=rng))
    return scans, np.array(motions)
