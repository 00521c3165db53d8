"""NumPy polyline helpers for the scenario generator (host code, not jitted).

Polylines are `[P, 2]` float64 arrays. Headings are unwrapped so that they can
be interpolated linearly in arc length; the curvature of a polyline is then
piecewise constant, which is what the bicycle-model inverse measures from a
log that follows it.
"""

from __future__ import annotations

import numpy as np

from cplanner_jax.data import libm
from cplanner_jax.data.datatypes import wrap_yaw


def arc_length(xy: np.ndarray) -> np.ndarray:
  """`[P, 2] -> [P]` cumulative arc length starting at 0."""
  seg = np.linalg.norm(np.diff(xy, axis=0), axis=-1)
  return np.concatenate([[0.0], np.cumsum(seg)])


def resample(xy: np.ndarray, spacing: float, closed: bool = False) -> np.ndarray:
  """Resamples a polyline at (almost) uniform `spacing`, keeping both ends.

  The number of points is chosen so that consecutive points are at most
  `spacing` apart, as in WOMD's 0.5 m roadgraph sampling.
  """
  if closed:
    xy = np.concatenate([xy, xy[:1]], axis=0)
  s = arc_length(xy)
  if s[-1] <= 0:
    return xy[:1].copy()
  num = int(np.ceil(s[-1] / spacing - 1e-9)) + 1
  t = np.linspace(0.0, s[-1], num)
  keep = np.concatenate([[True], np.diff(s) > 1e-12])
  s, xy = s[keep], xy[keep]
  return np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], -1)


def headings(xy: np.ndarray) -> np.ndarray:
  """`[P]` unwrapped tangent heading at each vertex (central differences)."""
  d = np.gradient(xy, axis=0)
  return np.unwrap(libm.arctan2(d[:, 1], d[:, 0]))


def curvature(xy: np.ndarray) -> np.ndarray:
  """`[P - 1]` curvature of each segment from the vertex headings."""
  return np.diff(headings(xy)) / np.maximum(np.diff(arc_length(xy)), 1e-9)


def left_normals(xy: np.ndarray) -> np.ndarray:
  h = headings(xy)
  return np.stack([-libm.sin(h), libm.cos(h)], -1)


def offset(xy: np.ndarray, lateral) -> np.ndarray:
  """Shifts a polyline by `lateral` metres to its left (scalar or `[P]`)."""
  return xy + left_normals(xy) * np.asarray(lateral, np.float64)[..., None]


def from_curvature(start_xy, start_heading: float, lengths, curvatures,
                   spacing: float = 0.5) -> np.ndarray:
  """Integrates piecewise-constant curvature segments into a polyline."""
  ks = np.concatenate([np.full(max(int(np.ceil(l / spacing)), 1), k)
                       for l, k in zip(lengths, curvatures)])
  ds = np.concatenate([np.full(max(int(np.ceil(l / spacing)), 1),
                               l / max(int(np.ceil(l / spacing)), 1))
                       for l in lengths])
  heading = start_heading + np.concatenate([[0.0], np.cumsum(ks * ds)])
  mid = heading[:-1] + 0.5 * ks * ds
  steps = np.stack([libm.cos(mid), libm.sin(mid)], -1) * ds[:, None]
  return np.asarray(start_xy, np.float64) + np.concatenate(
      [np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def bezier(p0, d0, p1, d1, handle: float | None = None,
           spacing: float = 0.5) -> np.ndarray:
  """Cubic Bezier from `p0` leaving along unit `d0` to `p1` arriving along `d1`."""
  p0, d0, p1, d1 = (np.asarray(v, np.float64) for v in (p0, d0, p1, d1))
  chord = np.linalg.norm(p1 - p0)
  if handle is None:
    # 0.55 of the half chord for a right angle approximates a circular arc.
    cos_turn = np.clip(np.dot(d0, d1), -1, 1)
    turn = libm.arccos(cos_turn)
    handle = chord * (0.36 if turn > 0.3 else 0.33)
  num = max(int(np.ceil(chord * 1.6 / spacing)), 8)
  t = np.linspace(0.0, 1.0, num)[:, None]
  c0, c1 = p0 + d0 * handle, p1 - d1 * handle
  xy = (libm.power(1 - t, 3) * p0 + 3 * (1 - t)**2 * t * c0 +
        3 * (1 - t) * t**2 * c1 + libm.power(t, 3) * p1)
  return resample(xy, spacing)


def project(points: np.ndarray, xy: np.ndarray, s: np.ndarray | None = None):
  """Nearest arc length on a polyline for each of `points` `[M, 2]`.

  Returns `(s_proj [M], lateral_distance [M])`.
  """
  if s is None:
    s = arc_length(xy)
  a, b = xy[:-1], xy[1:]
  ab = b - a
  len2 = np.maximum((ab**2).sum(-1), 1e-12)
  ap = points[:, None, :] - a[None]
  t = np.clip((ap * ab[None]).sum(-1) / len2[None], 0.0, 1.0)
  closest = a[None] + t[..., None] * ab[None]
  dist = np.linalg.norm(points[:, None, :] - closest, axis=-1)
  best = dist.argmin(axis=1)
  rows = np.arange(points.shape[0])
  seg_len = np.sqrt(len2)
  return s[best] + t[rows, best] * seg_len[best], dist[rows, best]


class Path:
  """A polyline with arc length and headings, evaluated at arbitrary `s`."""

  def __init__(self, xy: np.ndarray):
    self.xy = np.asarray(xy, np.float64)
    self.s = arc_length(self.xy)
    self.heading = headings(self.xy)
    self.length = float(self.s[-1])

  def at(self, s):
    """Position `[..., 2]` and wrapped heading `[...]` at arc lengths `s`."""
    s = np.clip(s, 0.0, self.length)
    x = np.interp(s, self.s, self.xy[:, 0])
    y = np.interp(s, self.s, self.xy[:, 1])
    return np.stack([x, y], -1), wrap_yaw(np.interp(s, self.s, self.heading))
