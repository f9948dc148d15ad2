#!/usr/bin/python3
"""Official-Python twin of `depthmot-bench tracker`: time per frame of the official BYTETracker.update.

  build/apps/depthmot-bench tracker --json ours.json --write-detections DETS
  /usr/bin/python3 tools/bench_tracker.py --bytetrack-src DIR --dets DETS [--json FILE] [--ours ours.json]
                                          [--runs 3] [--frames F]
  /usr/bin/python3 tools/bench_tracker.py --load official.json --ours ours.json   (tables only, no timing)

DIR holds the official ifzhang/ByteTrack yolox/tracker/ exported outside this repo (see
tools/bytetrack_golden.py, which provides the loader and its stand-ins). DETS/objects_<N>.det.txt are the
exact detections `depthmot-bench tracker` used; each frame is fed as an (N, 5) float64 tlbr + score array
(x2 = x + w, as on the C++ side) with img_info == img_size, default parameters (0.5, 0.8, buffer 30, 30 fps,
mot20 off), update() on every frame. Array building is outside the timed region; the timer
(time.perf_counter) covers the update() call only. As in the C++ bench, the per-frame time is the minimum
over the runs and the median, p90 (nearest rank) and mean over frames are reported.

Note: `lap` is replaced by a stand-in that embeds the cost in lap's (r+c) square matrix and solves it with
scipy.optimize.linear_sum_assignment, which is a compiled C LAP solver (like lap's lapjv); the IoU stand-in
for cython_bbox is vectorised numpy. So the baseline's hot loops are in C as in the original setup; the
rest (lists of STrack objects, per-track Kalman updates through numpy/scipy) is the official Python.

--ours FILE (the JSON of depthmot-bench tracker) adds a table with the ratios official / ours.
"""

import argparse
import glob
import json
import os
import re
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bytetrack_golden import (IMG_H, IMG_W, Config, frame_array, load_official,  # noqa: E402
                              make_tracker, read_det_file)


def percentile_nearest_rank(values, p):
    v = sorted(values)
    rank = int(np.ceil(p * len(v)))
    return v[max(rank, 1) - 1]


def ratio(a, b):
    r = a / b
    return f'{r:.0f}x' if r >= 10 else f'{r:.2f}x'


def time_file(bt, path, runs, frames):
    det_frames, last = read_det_file(path)
    if frames:
        last = frames
    arrays = [frame_array(det_frames.get(f, [])) for f in range(1, last + 1)]
    best = [float('inf')] * last
    ntracks = 0
    for r in range(runs):
        start = time.perf_counter()
        tracker = make_tracker(bt, Config())
        for i, arr in enumerate(arrays):
            a = arr.copy()  # update() divides the boxes in place
            t0 = time.perf_counter()
            out = tracker.update(a, (IMG_H, IMG_W), (IMG_H, IMG_W))
            us = (time.perf_counter() - t0) * 1e6
            best[i] = min(best[i], us)
            if r == 0:
                ntracks += len(out)
        print(f'  run {r + 1}/{runs}: {time.perf_counter() - start:.2f} s', file=sys.stderr)
    ndet = sum(len(a) for a in arrays)
    return {'dets_per_frame': ndet / last, 'tracks_per_frame': ntracks / last,
            'median_us': float(np.median(best)), 'p90_us': percentile_nearest_rank(best, 0.9),
            'mean_us': sum(best) / last, 'frames': last}


def time_all(a):
    files = []
    for p in glob.glob(os.path.join(a.dets, 'objects_*.det.txt')):
        m = re.fullmatch(r'objects_(\d+)\.det\.txt', os.path.basename(p))
        if m:
            files.append((int(m.group(1)), p))
    if not files:
        sys.exit(f'bench_tracker: no objects_<N>.det.txt in {a.dets}')
    bt = load_official(a.bytetrack_src)
    rows = []
    for n, path in sorted(files):
        print(f'objects {n}: {path}', file=sys.stderr)
        r = time_file(bt, path, a.runs, a.frames)
        r['objects'] = n
        rows.append(r)
    return rows


def print_tables(a, rows):
    frames = rows[0]['frames']
    print(f'BYTETracker.update (official Python, numpy {np.__version__}), {frames} frames, '
          f'per-frame minimum of {a.runs} runs\n')
    print('| objects | dets/frame | tracks/frame | median us/frame | p90 us/frame | mean us/frame |')
    print('|---:|---:|---:|---:|---:|---:|')
    for r in rows:
        print(f"| {r['objects']} | {r['dets_per_frame']:.1f} | {r['tracks_per_frame']:.1f} | "
              f"{r['median_us']:.1f} | {r['p90_us']:.1f} | {r['mean_us']:.1f} |")

    if a.json:
        tmp = a.json + '.tmp'
        with open(tmp, 'w') as f:
            json.dump({'framework': 'bytetrack-python', 'tracker': 'bytetrack', 'frames': frames,
                       'runs': a.runs, 'rows': rows}, f, indent=1)
        os.replace(tmp, a.json)

    if a.ours:
        with open(a.ours) as f:
            ours = {r['objects']: r for r in json.load(f)['rows']}
        print('\nratio = official Python / depthmot (above 1: depthmot is faster)\n')
        print('| objects | tracks/frame (ours / official) | depthmot median us | official median us | '
              'median ratio | depthmot p90 us | official p90 us | p90 ratio |')
        print('|---:|---:|---:|---:|---:|---:|---:|---:|')
        for r in rows:
            o = ours.get(r['objects'])
            if o is None:
                continue
            print(f"| {r['objects']} | {o['tracks_per_frame']:.2f} / {r['tracks_per_frame']:.2f} | "
                  f"{o['median_us']:.1f} | {r['median_us']:.1f} | {ratio(r['median_us'], o['median_us'])} | "
                  f"{o['p90_us']:.1f} | {r['p90_us']:.1f} | {ratio(r['p90_us'], o['p90_us'])} |")
            if abs(o['tracks_per_frame'] - r['tracks_per_frame']) > 1e-9:
                print(f"  warning: tracks/frame differ at {r['objects']} objects", file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--bytetrack-src', help='directory containing yolox/tracker/')
    ap.add_argument('--dets', help='directory of objects_<N>.det.txt files')
    ap.add_argument('--load', help='print the tables of a JSON written by --json instead of timing')
    ap.add_argument('--json', help='write the results here')
    ap.add_argument('--ours', help='JSON written by depthmot-bench tracker: print the ratio table')
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--frames', type=int, default=0, help='frames to run (default: all of the file)')
    a = ap.parse_args()
    if a.load:
        with open(a.load) as f:
            saved = json.load(f)
        a.runs = saved['runs']
        rows = saved['rows']
    elif a.bytetrack_src and a.dets:
        rows = time_all(a)
    else:
        ap.error('--bytetrack-src and --dets are required unless --load is given')
    print_tables(a, rows)


if __name__ == '__main__':
    main()
