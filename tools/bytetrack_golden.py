#!/usr/bin/python3
"""Golden ByteTrack outputs for tests/test_tracker_golden.cpp, produced by the *official* Python tracker.

  /usr/bin/python3 tools/bytetrack_golden.py --bytetrack-src DIR [--out tests/fixtures/tracker_golden]

DIR is a directory holding the official ifzhang/ByteTrack `yolox/tracker/` (byte_tracker.py, matching.py,
kalman_filter.py, basetrack.py), exported outside this repo, e.g.

  mkdir -p /tmp/bytetrack_official && git -C BYTETRACK_CHECKOUT archive HEAD yolox/tracker \
      | tar -x -C /tmp/bytetrack_official        # a clone of https://github.com/ifzhang/ByteTrack

Nothing of it is copied here. The official modules are imported with stand-ins for what Debian lacks
(`load_official`): `lap.lapjv` (lap's cost_limit semantics: the r x c cost embedded in an (r+c) square
matrix [[C, L/2], [L/2, 0]], solved exactly with scipy.optimize.linear_sum_assignment, -1 for unassigned),
`cython_bbox.bbox_overlaps` (the "+1 pixel" IoU with cython_bbox's operation order, float64), an empty `cv2`
(imported but unused by the tracker) and `np.float` (removed in numpy 1.24) aliased to float.

For each synthetic sequence (numpy-seeded, deterministic) it writes, into --out:
  <name>.det.txt       MOTChallenge detections `frame,-1,x,y,w,h,score,-1,-1,-1`, in the order fed to the
                       tracker, numbers with '%.17g' (box coordinates are multiples of 1/32, so they print
                       short and parse back exactly)
  <name>.expected.txt  the official output: one row `frame,id,x,y,w,h,score` ('%.17g') per reported track
                       per frame, in output order; x,y,w,h = track.tlwh (the Kalman posterior)
  <name>.cfg           `track_thresh match_thresh track_buffer frame_rate mot20`
The tracker sees the values parsed back from <name>.det.txt as tlbr = (x, y, x + w, y + h) (that is also
how the C++ test builds its boxes), with img_info == img_size (letterbox scale 1). update() is called on
every frame from 1 to the last frame of the det file (an empty (0, 5) array on frames without detections;
the official code handles it), and BaseTrack._count is reset before each sequence so ids start at 1.
"""

import argparse
import importlib
import os
import sys
import types
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

IMG_W, IMG_H = 1920, 1080
MAX_TOTAL_BYTES = 600 * 1024


# ----------------------------------------------------------------------------------------------------
# Stand-ins and loading of the official code


def _lapjv(cost, extend_cost=False, cost_limit=np.inf, return_cost=True):
    """lap.lapjv semantics on a dense float64 matrix (see the module docstring)."""
    cost = np.asarray(cost, dtype=np.float64)
    r, c = cost.shape
    x = np.full(r, -1, dtype=np.int64)
    y = np.full(c, -1, dtype=np.int64)
    if r == 0 or c == 0:
        return (0.0, x, y) if return_cost else (x, y)
    if np.isfinite(cost_limit):
        n = r + c
        ext = np.full((n, n), cost_limit / 2.0)
        ext[:r, :c] = cost
        ext[r:, c:] = 0.0
    elif extend_cost or r == c:
        n = max(r, c)
        ext = np.zeros((n, n))
        ext[:r, :c] = cost
    else:
        raise ValueError('lapjv: square matrix expected without extend_cost')
    rows, cols = linear_sum_assignment(ext)
    for i, j in zip(rows, cols):
        if i < r and j < c:
            x[i] = j
            y[j] = i
    total = float(cost[np.nonzero(x >= 0)[0], x[x >= 0]].sum())
    return (total, x, y) if return_cost else (x, y)


def _bbox_overlaps(boxes, query_boxes):
    """cython_bbox.bbox_overlaps: N x K IoU with the +1 convention, same operation order."""
    b = np.asarray(boxes, dtype=np.float64)
    q = np.asarray(query_boxes, dtype=np.float64)
    out = np.zeros((b.shape[0], q.shape[0]), dtype=np.float64)
    if out.size == 0:
        return out
    q_area = (q[:, 2] - q[:, 0] + 1) * (q[:, 3] - q[:, 1] + 1)
    b_area = (b[:, 2] - b[:, 0] + 1) * (b[:, 3] - b[:, 1] + 1)
    iw = np.minimum(b[:, None, 2], q[None, :, 2]) - np.maximum(b[:, None, 0], q[None, :, 0]) + 1
    ih = np.minimum(b[:, None, 3], q[None, :, 3]) - np.maximum(b[:, None, 1], q[None, :, 1]) + 1
    ok = (iw > 0) & (ih > 0)
    ua = b_area[:, None] + q_area[None, :] - iw * ih
    out[ok] = (iw * ih)[ok] / ua[ok]
    return out


def load_official(src):
    """Imports the official yolox/tracker modules from `src` with the stand-ins; returns the byte_tracker
    module (its BYTETracker, STrack, matching and BaseTrack via .matching / .BaseTrack)."""
    tracker_dir = os.path.join(src, 'yolox', 'tracker')
    if not os.path.isfile(os.path.join(tracker_dir, 'byte_tracker.py')):
        sys.exit(f'bytetrack_golden: {tracker_dir}/byte_tracker.py not found (see --help)')
    if not hasattr(np, 'float'):
        np.float = float  # removed in numpy 1.24, used by matching.py and byte_tracker.py
    sys.modules['lap'] = types.SimpleNamespace(lapjv=_lapjv)
    sys.modules['cython_bbox'] = types.SimpleNamespace(bbox_overlaps=_bbox_overlaps)
    try:
        import cv2  # noqa: F401
    except ImportError:
        sys.modules['cv2'] = types.ModuleType('cv2')
    try:
        import torch  # noqa: F401  (byte_tracker.py imports it; only used for 6+-column inputs)
    except ImportError:
        torch_stub = types.ModuleType('torch')
        torch_stub.nn = types.ModuleType('torch.nn')
        torch_stub.nn.functional = types.ModuleType('torch.nn.functional')
        sys.modules.update({'torch': torch_stub, 'torch.nn': torch_stub.nn,
                            'torch.nn.functional': torch_stub.nn.functional})
    # Package shells, so that no yolox/__init__.py of a full checkout runs.
    for name, path in (('yolox', os.path.join(src, 'yolox')), ('yolox.tracker', tracker_dir)):
        pkg = types.ModuleType(name)
        pkg.__path__ = [path]
        sys.modules[name] = pkg
    return importlib.import_module('yolox.tracker.byte_tracker')


def make_tracker(bt, cfg):
    args = types.SimpleNamespace(track_thresh=cfg.track_thresh, match_thresh=cfg.match_thresh,
                                 track_buffer=cfg.track_buffer, mot20=cfg.mot20)
    bt.BaseTrack._count = 0  # our tracker starts ids at 1 per tracker
    return bt.BYTETracker(args, frame_rate=cfg.frame_rate)


def frame_array(rows):
    """(N, 5) float64 tlbr + score from parsed (x, y, w, h, score) rows; x2 = x + w as in the C++ test."""
    arr = np.zeros((len(rows), 5), dtype=np.float64)
    for i, (x, y, w, h, s) in enumerate(rows):
        arr[i] = (x, y, x + w, y + h, s)
    return arr


def read_det_file(path):
    """MOT det rows -> {frame: [(x, y, w, h, score), ...]} in file order, and the last frame."""
    frames = {}
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            p = line.split(',')
            if len(p) < 7:
                sys.exit(f'{path}:{lineno}: expected at least 7 comma-separated fields')
            frames.setdefault(int(p[0]), []).append(tuple(float(v) for v in p[2:7]))
    return frames, max(frames) if frames else 0


# ----------------------------------------------------------------------------------------------------
# Synthetic sequences


@dataclass
class Config:
    track_thresh: float = 0.5
    match_thresh: float = 0.8
    track_buffer: int = 30
    frame_rate: int = 30
    mot20: bool = False

    def max_time_lost(self):
        return int(self.frame_rate / 30.0 * self.track_buffer)


@dataclass
class Spec:
    name: str
    cfg: Config
    seed: int
    frames: int
    objects: int
    life: tuple = (40, 120)      # frames an object exists (before clipping to the sequence)
    gaps: tuple = (1, 2, 3, 5, 8, 12, 20, 29, 30, 31, 32, 40)  # occlusion lengths drawn from
    p_gap: float = 0.8           # chance of each of an object's up to two gaps
    speed: float = 2.5           # px / frame, std of the velocity
    p_low: float = 0.06          # isolated low-score detections
    p_mid: float = 0.05          # scores in (track_thresh, det_thresh): match but never give birth
    p_fp: float = 0.12           # per-frame false positives (high score)
    p_fp_low: float = 0.15       # per-frame false positives (low score)
    p_dup: float = 0.03          # near-duplicate detections
    p_double: float = 0.3        # chance of a stretch of persistent duplicates (two tracks on one object)
    p_thr: float = 0.03          # scores exactly at / next to a threshold
    crossings: int = 2           # pairs of objects that cross
    at_start: int = 2            # objects present from frame 1 (tracks activated on frame 1)
    empty: tuple = ()            # frames with no detection at all
    region: tuple = (0, 0, IMG_W, IMG_H)  # where objects are spawned (x0, y0, x1, y1)
    h_range: tuple = (50, 220)


@dataclass
class Obj:
    start: int
    end: int
    cx: float
    cy: float
    vx: float
    vy: float
    w: float
    h: float
    base: float
    gaps: list = field(default_factory=list)     # (first, last) missing frames
    lows: list = field(default_factory=list)     # (first, last) frames with low scores
    doubles: list = field(default_factory=list)  # (first, last) frames with a persistent second detection


def q32(v):
    return np.round(v * 32.0) / 32.0


def threshold_scores(cfg):
    t, low, birth = cfg.track_thresh, 0.1, cfg.track_thresh + 0.1  # birth: double sum, as in Python
    return [t, low, birth, np.nextafter(birth, 0), np.nextafter(birth, 1), np.nextafter(t, 1),
            np.nextafter(t, 0), np.nextafter(low, 1)]


def make_objects(rng, spec):
    objs = []
    x0, y0, x1, y1 = spec.region
    for k in range(spec.objects):
        life = int(rng.integers(spec.life[0], spec.life[1] + 1))
        start = 1 if k < spec.at_start else int(rng.integers(1, max(2, spec.frames - 10)))
        end = min(spec.frames, start + life)
        h = float(np.exp(rng.uniform(np.log(spec.h_range[0]), np.log(spec.h_range[1]))))
        w = h * rng.uniform(0.35, 0.55)
        slow = rng.random() < 0.3
        sp = 0.3 if slow else spec.speed
        o = Obj(start, end, rng.uniform(x0, x1), rng.uniform(y0, y1), rng.normal(0, sp),
                rng.normal(0, sp * 0.3), w, h, rng.uniform(0.65, 0.97))
        for _ in range(2):
            if rng.random() < spec.p_gap and end - start > 10:
                g = int(rng.choice(spec.gaps))
                a = int(rng.integers(start + 2, max(start + 3, end - 2)))
                o.gaps.append((a, a + g - 1))
        if rng.random() < 0.5 and end - start > 10:
            a = int(rng.integers(start + 2, max(start + 3, end - 2)))
            o.lows.append((a, a + int(rng.integers(2, 7))))
        if rng.random() < spec.p_double and end - start > 10:
            a = int(rng.integers(start + 2, max(start + 3, end - 2)))
            o.doubles.append((a, a + int(rng.integers(3, 15))))
        objs.append(o)
    for _ in range(spec.crossings):  # two objects meeting in the middle of their lives
        meet = int(rng.integers(30, spec.frames - 30))
        cx, cy = rng.uniform(300, IMG_W - 300), rng.uniform(300, IMG_H - 300)
        h = rng.uniform(90, 180)
        v = rng.uniform(2.0, 5.0)
        for sign in (-1, 1):
            start, end = max(1, meet - 30), min(spec.frames, meet + 30)
            dy = rng.uniform(-15, 15)
            o = Obj(start, end, cx - sign * v * (meet - start), cy + dy - sign * 0.2 * (meet - start),
                    sign * v, sign * 0.2, h * 0.42, h * rng.uniform(0.9, 1.1), rng.uniform(0.7, 0.95))
            if sign > 0 and rng.random() < 0.7:  # the one behind is hidden while they overlap
                o.gaps.append((meet - int(rng.integers(2, 6)), meet + int(rng.integers(2, 8))))
            objs.append(o)
    return objs


def box_of(o, f, rng):
    t = f - o.start
    cx = o.cx + o.vx * t + rng.normal(0, 1.0)
    cy = o.cy + o.vy * t + rng.normal(0, 1.0)
    w = o.w * (1 + rng.normal(0, 0.02))
    h = o.h * (1 + rng.normal(0, 0.02))
    x1, y1, x2, y2 = cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2
    x1, y1, x2, y2 = max(x1, 0.0), max(y1, 0.0), min(x2, IMG_W - 1.0), min(y2, IMG_H - 1.0)
    if x2 - x1 < 8 or y2 - y1 < 16:
        return None  # outside the image (entering / leaving)
    x1, y1 = q32(x1), q32(y1)
    return [x1, y1, q32(x2) - x1, q32(y2) - y1]


def score_q(s):
    return float(min(0.99609375, np.round(s * 256.0) / 256.0))


def generate(spec):
    rng = np.random.default_rng(spec.seed)
    cfg = spec.cfg
    birth = cfg.track_thresh + 0.1
    low_range = (0.1 + 1 / 256, cfg.track_thresh - 1 / 256)
    objs = make_objects(rng, spec)
    thr = threshold_scores(cfg)
    persistent_fps = []  # [frames left, box]
    frames = {}
    for f in range(1, spec.frames + 1):
        dets = []
        for o in objs:
            if not (o.start <= f <= o.end) or any(a <= f <= b for a, b in o.gaps):
                continue
            b = box_of(o, f, rng)
            if b is None:
                continue
            if any(a <= f <= e for a, e in o.lows) or rng.random() < spec.p_low:
                s = score_q(rng.uniform(*low_range))
            elif rng.random() < spec.p_mid:
                s = score_q(rng.uniform(cfg.track_thresh + 1 / 256, birth - 1 / 256))
            else:
                s = score_q(np.clip(o.base + rng.normal(0, 0.03), birth, 0.99))
            if rng.random() < spec.p_thr:
                s = float(rng.choice(thr))
            dets.append(b + [s])
            if any(a <= f <= e for a, e in o.doubles):  # a second box, 1-3 px off, also high
                d = [q32(b[0] + rng.uniform(1, 3)), q32(b[1] + rng.uniform(-2, 2)), b[2], b[3]]
                dets.append(d + [score_q(max(birth, s - 0.05))])
            elif rng.random() < spec.p_dup:  # near duplicate: shifted, rescaled, lower score
                d = [q32(b[0] + rng.normal(0, 3)), q32(b[1] + rng.normal(0, 3)),
                     q32(b[2] * rng.uniform(0.95, 1.08)), q32(b[3] * rng.uniform(0.95, 1.08))]
                dets.append(d + [score_q(max(0.12, s - rng.uniform(0.05, 0.3)))])
        if rng.random() < spec.p_fp:
            h = rng.uniform(40, 200)
            b = [q32(rng.uniform(0, IMG_W - h)), q32(rng.uniform(0, IMG_H - h)), q32(h * 0.45), q32(h)]
            persistent_fps.append([int(rng.choice([1, 1, 1, 2, 3, 4])), b,
                                   score_q(rng.uniform(birth, 0.9))])
        for p in persistent_fps:
            if p[0] > 0:
                p[1] = [q32(p[1][0] + rng.normal(0, 1)), q32(p[1][1] + rng.normal(0, 1)), p[1][2], p[1][3]]
                dets.append(list(p[1]) + [p[2]])
                p[0] -= 1
        persistent_fps = [p for p in persistent_fps if p[0] > 0]
        if rng.random() < spec.p_fp_low:
            h = rng.uniform(40, 200)
            dets.append([q32(rng.uniform(0, IMG_W - h)), q32(rng.uniform(0, IMG_H - h)), q32(h * 0.45),
                         q32(h), score_q(rng.uniform(0.05, cfg.track_thresh))])
        if f in spec.empty:
            dets = []
        if f == spec.frames and not dets:  # the last frame must have a detection (it ends the sequence)
            dets.append([100.0, 100.0, 40.0, 90.0, 0.03125])
        frames[f] = [dets[i] for i in rng.permutation(len(dets))]
    return frames


SPECS = [
    Spec('default_mixed', Config(0.5, 0.8, 30, 30, False), seed=101, frames=180, objects=8,
         empty=(40, 41, 97, 150, 151, 152)),
    Spec('mot20_crowd', Config(0.6, 0.7, 30, 30, True), seed=202, frames=100, objects=18, life=(20, 45),
         region=(500, 300, 1100, 700), h_range=(60, 130), speed=1.5, p_dup=0.08, crossings=3, empty=(60,)),
    Spec('mot17_t06_m09', Config(0.6, 0.9, 30, 30, False), seed=303, frames=120, objects=7,
         empty=(20, 21)),
    Spec('thresh07', Config(0.7, 0.8, 30, 30, False), seed=404, frames=100, objects=8, p_thr=0.12,
         p_mid=0.1, empty=(70,)),
    Spec('fps10', Config(0.5, 0.8, 30, 10, False), seed=505, frames=100, objects=7,
         gaps=(1, 3, 8, 9, 10, 11, 12, 14), speed=1.0, empty=(33, 34, 35)),
    Spec('fps25', Config(0.5, 0.8, 30, 25, False), seed=606, frames=110, objects=5,
         gaps=(2, 6, 23, 24, 25, 26, 27, 28), speed=0.8, life=(70, 140), crossings=1, empty=(90,)),
    Spec('buffer8_fps25', Config(0.5, 0.8, 8, 25, False), seed=707, frames=100, objects=8,
         gaps=(1, 3, 4, 5, 6, 7, 8, 10), speed=1.0, empty=(50, 51)),
]


# ----------------------------------------------------------------------------------------------------
# Running the official tracker


class Coverage:
    """Counts official-code events by wrapping a few methods (for the coverage summary only)."""

    def __init__(self, bt):
        self.c = {}
        self.bt = bt
        st = bt.STrack
        self.orig = (st.re_activate, st.activate, st.mark_removed, bt.matching.linear_assignment,
                     bt.remove_duplicate_stracks)
        re_activate, activate, mark_removed, linear_assignment, remove_dup = self.orig
        cov = self

        def w_re_activate(s, *a, **k):
            cov.add('refind (lost track matched again)')
            if s.state == cov.bt.TrackState.Removed:
                cov.add('refind of a track expired on the previous frame')
            return re_activate(s, *a, **k)

        def w_activate(s, *a, **k):
            cov.add('births')
            return activate(s, *a, **k)

        def w_mark_removed(s):
            cov.add('removed (expired or unconfirmed)' if s.is_activated else 'unconfirmed removed')
            return mark_removed(s)

        def w_linear_assignment(cost, thresh):
            m, ua, ub = linear_assignment(cost, thresh)
            cov.add(f'matches at limit {thresh}', len(m))
            return m, ua, ub

        def w_remove_dup(a, b):
            ra, rb = remove_dup(a, b)
            cov.add('remove_duplicate_stracks drops', len(a) + len(b) - len(ra) - len(rb))
            return ra, rb

        st.re_activate, st.activate, st.mark_removed = w_re_activate, w_activate, w_mark_removed
        bt.matching.linear_assignment = w_linear_assignment
        bt.remove_duplicate_stracks = w_remove_dup

    def add(self, key, n=1):
        self.c[key] = self.c.get(key, 0) + n

    def restore(self):
        st, bt = self.bt.STrack, self.bt
        st.re_activate, st.activate, st.mark_removed, bt.matching.linear_assignment, \
            bt.remove_duplicate_stracks = self.orig


def fmt(v):
    return '%.17g' % float(v)


def run_sequence(bt, cfg, det_frames, last_frame):
    tracker = make_tracker(bt, cfg)
    rows = []
    for f in range(1, last_frame + 1):
        arr = frame_array(det_frames.get(f, []))
        for t in tracker.update(arr, (IMG_H, IMG_W), (IMG_H, IMG_W)):
            x, y, w, h = t.tlwh
            rows.append(','.join([str(f), str(t.track_id)] + [fmt(v) for v in (x, y, w, h, t.score)]))
    return rows


def write(path, text):
    tmp = path + '.tmp'
    with open(tmp, 'w') as f:
        f.write(text)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--bytetrack-src', required=True, help='directory containing yolox/tracker/')
    ap.add_argument('--out', default='tests/fixtures/tracker_golden')
    a = ap.parse_args()
    bt = load_official(a.bytetrack_src)
    os.makedirs(a.out, exist_ok=True)
    total = 0
    for spec in SPECS:
        cfg = spec.cfg
        frames = generate(spec)
        det_lines = [','.join([str(f), '-1'] + [fmt(v) for v in d] + ['-1', '-1', '-1'])
                     for f in sorted(frames) for d in frames[f]]
        det_path = os.path.join(a.out, spec.name + '.det.txt')
        write(det_path, '\n'.join(det_lines) + '\n')
        det_frames, last = read_det_file(det_path)  # the tracker sees exactly the parsed values
        cov = Coverage(bt)
        try:
            rows = run_sequence(bt, cfg, det_frames, last)
        finally:
            cov.restore()
        write(os.path.join(a.out, spec.name + '.expected.txt'), '\n'.join(rows) + '\n')
        write(os.path.join(a.out, spec.name + '.cfg'), '%s %s %d %d %d\n' % (
            fmt(cfg.track_thresh), fmt(cfg.match_thresh), cfg.track_buffer, cfg.frame_rate, int(cfg.mot20)))
        size = sum(os.path.getsize(os.path.join(a.out, spec.name + e))
                   for e in ('.det.txt', '.expected.txt', '.cfg'))
        total += size
        ndet = sum(len(v) for v in det_frames.values())
        nempty = sum(1 for f in range(1, last + 1) if not det_frames.get(f))
        ids = {int(r.split(',')[1]) for r in rows}
        print(f'{spec.name}: {last} frames ({nempty} empty), {ndet} detections, {len(rows)} output rows, '
              f'{len(ids)} reported ids, max_time_lost {cfg.max_time_lost()}, {size} bytes')
        for k in sorted(cov.c):
            print(f'    {k}: {cov.c[k]}')
    print(f'total {total} bytes')
    if total > MAX_TOTAL_BYTES:
        sys.exit(f'bytetrack_golden: fixtures total {total} bytes, over the {MAX_TOTAL_BYTES} budget')


if __name__ == '__main__':
    main()
