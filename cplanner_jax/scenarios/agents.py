"""Traffic participants for generated scenes: sizes, background traffic,
parked cars and pedestrians (host NumPy)."""

from __future__ import annotations

import numpy as np

from cplanner_jax.data import libm
from cplanner_jax.scenarios import polyline, traffic

# Realistic box sizes (m) per kind: (length, width, height) ranges.
_SIZES = {
    'car': ((4.2, 5.1), (1.75, 2.05), (1.4, 1.8)),
    'suv': ((4.7, 5.4), (1.9, 2.1), (1.7, 2.0)),
    'truck': ((7.0, 11.0), (2.3, 2.6), (2.8, 3.6)),
    'cyclist': ((1.6, 1.9), (0.5, 0.8), (1.6, 1.9)),
    'pedestrian': ((0.5, 0.9), (0.5, 0.9), (1.5, 1.9)),
}


# Bumper gaps (m): between parked cars in a row, and a queue's rest gap
# (IDM's minimum gap). Issue 12 asked for 0.1-0.5 m parked gaps; measured,
# that puts the smallest vehicle gap of a scene at 0.11 m against the real
# 0.21 (3 shared records; 0.72 over 10 in the issue), as a row holds ~15
# gaps: drawn wider, the scene's smallest lands near the real one.
PARKED_GAP = (0.2, 1.2)
QUEUE_GAP = (1.0, 3.0)


def size(rng, kind: str):
  if kind == 'vehicle':
    kind = rng.choice(['car', 'suv', 'truck'], p=[0.7, 0.25, 0.05])
  return tuple(float(rng.uniform(*r)) for r in _SIZES[kind])


def vehicle(rng, route, s0, v0, v_desired, *, kind='vehicle', role='background',
            **kw):
  length, width, height = size(rng, kind)
  params = dict(headway=float(rng.uniform(1.0, 1.8)),
                accel=float(rng.uniform(1.2, 2.0)),
                decel=float(rng.uniform(2.0, 3.0)),
                t_gap=float(rng.uniform(2.5, 4.0)),
                min_gap=float(rng.uniform(*QUEUE_GAP)))
  params.update(kw)
  return traffic.Agent(kind=kind, length=length, width=width, height=height,
                       route=route, s0=float(s0), v0=float(v0),
                       v_desired=float(v_desired), role=role, **params)


def random_route(rng, road_map, start_lane, min_length=260.0, avoid=()):
  """Random walk through lane successors starting at `start_lane`."""
  seq, total = [start_lane], road_map.lanes[start_lane].length
  while total < min_length:
    nxt = [l for l in road_map.lanes[seq[-1]].successors
           if l not in avoid and road_map.lanes[l].kind == 'drive']
    if not nxt:
      break
    weights = np.array([road_map.lanes[l].route_weight for l in nxt])
    if np.all(weights == weights[0]):
      choice = nxt[int(rng.integers(len(nxt)))]
    else:
      choice = nxt[int(rng.choice(len(nxt), p=weights / weights.sum()))]
    if choice in seq:
      break
    seq.append(choice)
    total += road_map.lanes[choice].length
  return seq


def lane_route(road_map, lane_ids):
  """The route along `lane_ids`, one object per map and sequence: agents
  driving the same lanes share it, and with it its cached lane ranges and
  speed profile (routes are never modified in place)."""
  key = tuple(int(l) for l in lane_ids)
  route = road_map.routes.get(key)
  if route is None:
    route = traffic.route_from_lanes(road_map.lanes, key)
    road_map.routes[key] = route
  return route


class Occupancy:
  """Initial positions per lane, so that spawns keep safe gaps.

  `chains` {lane id: (chain, offset)} places the segments of one lane (a
  corridor lane split at junctions) on one line, so that gaps and
  reservations carry across segment ends; other lanes are their own chain.
  """

  def __init__(self, chains=None):
    self.chains = chains or {}
    self.by_lane = {}

  def _on_chain(self, lane, s):
    chain, offset = self.chains.get(lane, (lane, 0.0))
    return chain, offset + s

  def add(self, lane, s, half_length, margin_back=0.0, margin_front=0.0):
    chain, s = self._on_chain(lane, s)
    self.by_lane.setdefault(chain, []).append(
        (s - half_length - margin_back, s + half_length + margin_front))

  def free(self, lane, s, half_length, gap):
    chain, s = self._on_chain(lane, s)
    for a, b in self.by_lane.get(chain, []):
      if s + half_length + gap > a and s - half_length - gap < b:
        return False
    return True


def spawn_background(rng, road_map, agents, occupancy, lanes, *, density,
                     speed, cyclist_lanes=(), min_s=0.0):
  """Fills the given lanes with IDM vehicles at random safe gaps.

  Args:
    density: mean vehicles per 100 m of lane.
    speed: typical desired speed (m/s).
  """
  for lane_id in lanes:
    lane = road_map.lanes[lane_id]
    s = float(rng.uniform(0.0, 12.0)) + min_s
    while s < lane.length - 3.0:
      is_cyclist = lane_id in cyclist_lanes and rng.random() < 0.15
      kind = 'cyclist' if is_cyclist else 'vehicle'
      v_des = (rng.uniform(4.0, 7.0) if is_cyclist else
               speed * rng.uniform(0.8, 1.1))
      seq = random_route(rng, road_map, lane_id)
      route = lane_route(road_map, seq)
      agent = vehicle(rng, route, s, 0.0, v_des, kind=kind)
      half = agent.length / 2
      # Somewhat under the IDM equilibrium gap: dense urban traffic, which
      # settles during the warm-up.
      gap = 2.5 + v_des * agent.headway * 0.6
      if occupancy.free(lane_id, s, half, gap):
        # No faster than the route allows there (a car spawned just before
        # a turn is already slowing for it).
        agent.v0 = float(min(v_des * rng.uniform(0.75, 1.0), np.interp(
            s, route.s, route.speed_limits(road_map.lanes))))
        agents.append(agent)
        occupancy.add(lane_id, s, half)
      spacing = 100.0 / max(density, 1e-3)
      s += half * 2 + gap + float(rng.exponential(spacing))


def spawn_entering(rng, road_map, agents, lanes, *, density, speed,
                   horizon: float):
  """Vehicles that enter the map at the start of `lanes` during the log.

  Each starts at a negative arc length (-v t_enter), i.e. before its route,
  so it is invalid until it reaches the map entry at `t_enter` s; arrivals
  are at least 2 s apart and follow the lane's traffic (`density` vehicles
  per 100 m at `speed`), so IDM keeps them behind whoever is ahead.
  """
  for lane_id in lanes:
    v_des = float(speed * rng.uniform(0.8, 1.05))
    mean_headway = 100.0 / max(density * v_des, 1e-3)
    t = float(rng.uniform(1.5, 4.0))
    while t < horizon:
      seq = random_route(rng, road_map, lane_id)
      route = lane_route(road_map, seq)
      v0 = float(v_des * rng.uniform(0.85, 1.0))
      agents.append(vehicle(rng, route, -v0 * t, v0, v_des))
      t += 2.0 + float(rng.exponential(mean_headway))


def spawn_parked(rng, agents, ref_line, lateral, s_range, heading_sign=1.0,
                 fill=0.6):
  """Parked cars along `ref_line` at `lateral` offset over `s_range` (m)."""
  path = traffic.Route(ref_line, np.full(len(ref_line), -1),
                       np.zeros(len(ref_line)))
  s = s_range[0] + float(rng.uniform(0, 4))
  while s < s_range[1] - 3:
    length, width, height = size(rng, 'car')
    if rng.random() < fill:
      xy, h = path.at(s + length / 2)
      n = np.array([-libm.sin(h), libm.cos(h)])
      yaw = h if heading_sign > 0 else h + np.pi
      lat = (np.interp(s + length / 2, path.s, lateral)
             if np.ndim(lateral) else lateral)
      agents.append(traffic.Agent(kind='vehicle', length=length, width=width,
                                  height=height, xy=xy + lat * n,
                                  yaw=float(yaw), role='parked'))
    s += length + float(rng.uniform(*PARKED_GAP))


def pedestrian(rng, route, s0, v_desired=None, role='background'):
  length, width, height = size(rng, 'pedestrian')
  v_des = float(v_desired or rng.uniform(1.0, 1.6))
  return traffic.Agent(kind='pedestrian', length=length, width=width,
                       height=height, route=route, s0=float(s0),
                       v0=float(v_des * rng.uniform(0.0, 1.0)),
                       v_desired=v_des, headway=1.0, accel=0.8, decel=1.5,
                       min_gap=0.6, t_gap=3.0, role=role)


def sidewalk_walkers(rng, agents, line, count):
  """`count` pedestrians walking along an off-road polyline (either way)."""
  for _ in range(count):
    xy = line if rng.random() < 0.5 else line[::-1].copy()
    route = traffic.Route(xy, np.full(len(xy), -1), np.zeros(len(xy)))
    s0 = float(rng.uniform(0, max(route.length - 20.0, 1.0)))
    agents.append(pedestrian(rng, route, s0))


def standing_pedestrians(rng, agents, line, count):
  """`count` pedestrians standing still (waiting, chatting) on `line`."""
  s_line = polyline.arc_length(line)
  for _ in range(count):
    length, width, height = size(rng, 'pedestrian')
    s = float(rng.uniform(0.0, s_line[-1]))
    xy = np.stack([np.interp(s, s_line, line[:, 0]),
                   np.interp(s, s_line, line[:, 1])])
    agents.append(traffic.Agent(kind='pedestrian', length=length, width=width,
                                height=height, xy=xy,
                                yaw=float(rng.uniform(-np.pi, np.pi)),
                                role='parked'))


def walk_route(road_map, walk_lane, before: float = 6.0, after: float = 25.0):
  """A crosswalk path with sidewalk run-up and continuation (straight)."""
  lane = road_map.lanes[walk_lane]
  d0 = lane.xy[1] - lane.xy[0]
  d0 /= np.linalg.norm(d0)
  # Approach along the sidewalk (perpendicular to the crossing), then cross.
  side = np.array([-d0[1], d0[0]])
  pre = polyline.resample(np.stack([lane.xy[0] - side * before, lane.xy[0]]),
                          0.5)[:-1]
  post = polyline.resample(np.stack([lane.xy[-1], lane.xy[-1] - side * after]),
                           0.5)[1:]
  # Round the corners so that the path heading changes smoothly.
  return traffic.route_from_lanes(road_map.lanes, [walk_lane], pre=pre,
                                  post=post)
