#!/usr/bin/env python3
"""Golden fixtures for depthmot's SORT tracker (tracker/sort.h), produced by the official abewley/sort code.

Usage:
  # sort.py from a checkout of https://github.com/abewley/sort (not copied into this repository)
  cp SORT_CHECKOUT/sort.py /tmp/sort_official/sort.py
  /usr/bin/python3 tools/sort_golden.py --sort-py /tmp/sort_official/sort.py \
      --out tests/fixtures/tracker_sort

Needs only numpy and scipy (Debian python3-numpy / python3-scipy). sort.py imports
  * filterpy.kalman.KalmanFilter: filterpy is not packaged by Debian, so a minimal numpy stand-in is
    installed in sys.modules below. It has filterpy's defaults (x = 0, P = Q = F = I, H = 0, R = I,
    alpha^2 = 1, inv = numpy.linalg.inv) and the exact arithmetic of filterpy 1.4.5's KalmanFilter:
      predict: x = dot(F, x); P = alpha_sq * dot(dot(F, P), F.T) + Q
      update:  y = z - dot(H, x); PHT = dot(P, H.T); S = dot(H, PHT) + R; SI = inv(S); K = dot(PHT, SI)
               x = x + dot(K, y); I_KH = I - dot(K, H)
               P = dot(dot(I_KH, P), I_KH.T) + dot(dot(K, R), K.T)        (Joseph form)
    (control input B u, custom R/H arguments, likelihood bookkeeping and the x_prior/x_post copies are
    not used by sort.py and omitted).
  * matplotlib and skimage, for display only: replaced by empty stub modules.
  * lap (optional): not installed, so sort.py's linear_assignment falls back to
    scipy.optimize.linear_sum_assignment.

The script generates deterministic synthetic sequences (seeded numpy RandomState) and writes, per sequence:
  <name>.det.txt       MOT det rows "frame,-1,x1,y1,w,h,score,-1,-1,-1", numbers printed '%.17g'
  <name>.expected.txt  official output rows "frame,id,x1,y1,w,h" ('%.17g'), w = x2 - x1, h = y2 - y1 from
                       the official (x1, y1, x2, y2, id) rows, frames in order, rows in the returned order
and manifest.txt with one line "name max_age min_hits iou_threshold" per sequence. The official code is fed
the values parsed back from the det file with np.loadtxt, converted like sort.py's demo
(dets[:, 2:4] += dets[:, 0:2]); Sort.update is called for every frame 1..last (empty frames included) and
KalmanBoxTracker.count is reset to 0 before each sequence.
"""

import argparse
import importlib.util
import os
import sys
import types

import numpy as np


class KalmanFilter:
  """numpy stand-in for filterpy.kalman.KalmanFilter (predict/update arithmetic of filterpy 1.4.5)."""

  def __init__(self, dim_x, dim_z, dim_u=0):
    self.dim_x = dim_x
    self.dim_z = dim_z
    self.x = np.zeros((dim_x, 1))
    self.P = np.eye(dim_x)
    self.Q = np.eye(dim_x)
    self.B = None
    self.F = np.eye(dim_x)
    self.H = np.zeros((dim_z, dim_x))
    self.R = np.eye(dim_z)
    self._alpha_sq = 1.
    self._I = np.eye(dim_x)
    self.inv = np.linalg.inv

  def predict(self):
    self.x = np.dot(self.F, self.x)
    self.P = self._alpha_sq * np.dot(np.dot(self.F, self.P), self.F.T) + self.Q

  def update(self, z):
    z = np.asarray(z, dtype=float).reshape((self.dim_z, 1))
    self.y = z - np.dot(self.H, self.x)
    PHT = np.dot(self.P, self.H.T)
    self.S = np.dot(self.H, PHT) + self.R
    self.SI = self.inv(self.S)
    self.K = np.dot(PHT, self.SI)
    self.x = self.x + np.dot(self.K, self.y)
    I_KH = self._I - np.dot(self.K, self.H)
    self.P = np.dot(np.dot(I_KH, self.P), I_KH.T) + np.dot(np.dot(self.K, self.R), self.K.T)


def install_stubs():
  filterpy = types.ModuleType('filterpy')
  kalman = types.ModuleType('filterpy.kalman')
  kalman.KalmanFilter = KalmanFilter
  filterpy.kalman = kalman
  mpl = types.ModuleType('matplotlib')
  mpl.use = lambda *a, **k: None
  plt = types.ModuleType('matplotlib.pyplot')
  patches = types.ModuleType('matplotlib.patches')
  mpl.pyplot = plt
  mpl.patches = patches
  skimage = types.ModuleType('skimage')
  skimage.io = types.ModuleType('skimage.io')
  sys.modules.update({
      'filterpy': filterpy, 'filterpy.kalman': kalman, 'matplotlib': mpl, 'matplotlib.pyplot': plt,
      'matplotlib.patches': patches, 'skimage': skimage, 'skimage.io': skimage.io})


def load_sort(path):
  install_stubs()
  spec = importlib.util.spec_from_file_location('official_sort', path)
  mod = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(mod)
  return mod


# ----------------------------------------------------------------------------------------------------------
# Synthetic sequences. An object is (birth, death, cx0, cy0, vx, vy, w, h, growth per frame); gaps are frames
# where its detection is dropped.


def render(rng, n_frames, objects, gaps, noise_px, clutter=(), empty_frames=()):
  """Returns rows (frame, x1, y1, w, h, score) with detections shuffled within each frame."""
  rows = []
  for f in range(1, n_frames + 1):
    frame_rows = []
    if f not in empty_frames:
      for k, (b, d, cx, cy, vx, vy, w, h, g) in enumerate(objects):
        if not (b <= f <= d) or f in gaps.get(k, ()):
          continue
        t = f - b
        scale = (1.0 + g) ** t
        ww = w * scale * (1.0 + 0.02 * rng.randn())
        hh = h * scale * (1.0 + 0.02 * rng.randn())
        x = cx + vx * t + noise_px * rng.randn()
        y = cy + vy * t + noise_px * rng.randn()
        frame_rows.append((x - ww / 2, y - hh / 2, ww, hh))
      for (cf, cx, cy, w, h) in clutter:
        if cf == f:
          frame_rows.append((cx - w / 2, cy - h / 2, w, h))
    order = rng.permutation(len(frame_rows))
    for i in order:
      rows.append((f,) + tuple(frame_rows[i]) + (0.3 + 0.7 * rng.rand(),))
  return rows, n_frames


def seq_crossing():
  rng = np.random.RandomState(11)
  objects = [
      (1, 60, 100, 200, 4.0, 0.3, 40, 100, 0.0),     # walks right
      (1, 60, 340, 205, -4.0, -0.2, 42, 104, 0.0),   # walks left, crosses the first around frame 30
      (3, 58, 200, 120, 0.5, 3.0, 38, 95, 0.003),    # walks down through both
      (10, 60, 500, 300, -2.0, 0.0, 60, 140, -0.002),
  ]
  return render(rng, 60, objects, {}, 1.0), dict(max_age=1, min_hits=3, iou_threshold=0.3)


def seq_misses():
  rng = np.random.RandomState(22)
  objects = [
      (1, 50, 80, 150, 2.0, 0.5, 50, 120, 0.0),
      (1, 50, 300, 150, -1.0, 1.0, 45, 110, 0.0),
      (1, 50, 500, 300, 0.0, -2.0, 55, 130, 0.0),
      (2, 50, 650, 100, -3.0, 1.5, 40, 90, 0.0),
  ]
  gaps = {0: {15}, 1: {20, 21}, 2: {25, 26, 27}, 3: {12, 30}}
  return (render(rng, 50, objects, gaps, 0.8, empty_frames={40}),
          dict(max_age=1, min_hits=3, iou_threshold=0.3))


def seq_births():
  rng = np.random.RandomState(33)
  objects = [
      (1, 45, 100, 100, 1.5, 1.0, 40, 100, 0.0),
      (2, 60, 400, 120, -1.5, 1.0, 45, 105, 0.0),
      (5, 30, 250, 400, 2.5, -1.0, 35, 80, 0.004),
      (10, 60, 600, 350, -2.0, -1.0, 50, 120, 0.0),
      (20, 60, 150, 300, 3.0, 0.0, 42, 98, 0.0),
      (21, 40, 170, 305, 2.8, 0.1, 44, 100, 0.0),   # born next to the previous one, walks alongside
  ]
  gaps = {0: {12, 13}, 3: {30, 31, 32}, 1: {40, 41, 42, 43, 44}}
  clutter = [(7, 300, 250, 30, 60), (15, 520, 80, 25, 50), (16, 520, 82, 25, 50), (33, 90, 420, 30, 70)]
  return (render(rng, 60, objects, gaps, 1.2, clutter=clutter),
          dict(max_age=3, min_hits=2, iou_threshold=0.3))


def seq_dense():
  rng = np.random.RandomState(44)
  objects = []
  for k in range(8):
    objects.append((1 + int(rng.randint(0, 6)), 40, 80 + 80 * k + 10 * rng.randn(), 200 + 40 * rng.randn(),
                    2.0 * rng.randn(), 1.0 * rng.randn(), 40 + 10 * rng.rand(), 100 + 20 * rng.rand(), 0.0))
  gaps = {2: {18}, 5: {22, 23}}
  return (render(rng, 40, objects, gaps, 1.5), dict(max_age=2, min_hits=3, iou_threshold=0.2))


def seq_rejects():
  """A frame where the LAP pairs a track with a detection it barely overlaps and the post-filter rejects it.

  Frame 8: A is missed, B has a duplicate detection (two candidates for one track: LAP path), C is born just
  beside A's prediction (IoU ~0.15, so the LAP pairs it with A and the post-filter rejects it) and D is born
  far away. Detections are in the order [B', C, B, D], so the official unmatched order is [B', D, C] (rejected
  pairs last) and the new ids follow it.
  """
  rng = np.random.RandomState(55)
  rows = []
  for f in range(1, 21):
    jit = lambda: 0.3 * rng.randn()
    a = (100 + 2 * (f - 1) + jit(), 100 + jit(), 40, 100)
    b = (300 + 1 * (f - 1) + jit(), 100 + jit(), 40, 100)
    c = (100 + 2 * (f - 1) + 32 + jit(), 100 + jit(), 40, 100)
    d = (600 - 1 * (f - 1) + jit(), 300 + jit(), 50, 120)
    if f < 8:
      frame = [a, b]
    elif f == 8:
      frame = [(b[0] + 7, b[1] + 1, 40, 100), c, b, d]
    else:
      frame = [d, a, c, b]
    for box in frame:
      rows.append((f,) + tuple(box) + (0.3 + 0.7 * rng.rand(),))
  return (rows, 20), dict(max_age=1, min_hits=1, iou_threshold=0.3)


SEQUENCES = [('crossing', seq_crossing), ('misses', seq_misses), ('births', seq_births), ('dense', seq_dense),
             ('rejects', seq_rejects)]


def fmt(v):
  return '%.17g' % v


def write_atomic(path, text):
  tmp = path + '.tmp'
  with open(tmp, 'w') as f:
    f.write(text)
  os.replace(tmp, path)


def main():
  ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
  ap.add_argument('--sort-py', default='/tmp/sort_official/sort.py')
  ap.add_argument('--out', default='tests/fixtures/tracker_sort')
  args = ap.parse_args()
  sort = load_sort(args.sort_py)
  os.makedirs(args.out, exist_ok=True)
  manifest = []
  for name, make in SEQUENCES:
    (rows, n_frames), cfg = make()
    det_path = os.path.join(args.out, name + '.det.txt')
    det_lines = ['%d,-1,%s,-1,-1,-1\n' % (r[0], ','.join(fmt(v) for v in r[1:])) for r in rows]
    write_atomic(det_path, ''.join(det_lines))
    seq_dets = np.loadtxt(det_path, delimiter=',')
    sort.KalmanBoxTracker.count = 0
    tracker = sort.Sort(**cfg)
    out = []
    for frame in range(1, n_frames + 1):
      dets = seq_dets[seq_dets[:, 0] == frame, 2:7]
      dets[:, 2:4] += dets[:, 0:2]
      for d in tracker.update(dets):
        out.append('%d,%d,%s,%s,%s,%s\n' % (frame, int(d[4]), fmt(d[0]), fmt(d[1]), fmt(d[2] - d[0]),
                                            fmt(d[3] - d[1])))
    write_atomic(os.path.join(args.out, name + '.expected.txt'), ''.join(out))
    manifest.append('%s %d %d %s\n' % (name, cfg['max_age'], cfg['min_hits'], fmt(cfg['iou_threshold'])))
    print('%s: %d frames, %d detections, %d output rows, %d ids' %
          (name, n_frames, len(rows), len(out), sort.KalmanBoxTracker.count))
  write_atomic(os.path.join(args.out, 'manifest.txt'), ''.join(manifest))


if __name__ == '__main__':
  main()
