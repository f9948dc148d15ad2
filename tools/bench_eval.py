#!/usr/bin/env python3
"""Times depthmot-eval against the official TrackEval on the same files (docs/benchmarks.md "Evaluation").

Writes one synthetic MOTChallenge sequence (default 2,000 frames, 100 objects per frame: ground truth moving
with constant velocity, a tracker output with jitter, misses, false positives and id swaps) in TrackEval's
layout under --work, then times, as a user runs them, whole evaluations of HOTA + CLEAR + Identity:
* TrackEval (JonathonLuiten/TrackEval, exported outside the repo) in-process: Evaluator.evaluate, which
  includes reading the files, single process (USE_PARALLEL False);
* `depthmot-eval --gt-root ... --res-root ... --json ...` as a subprocess (wall time, includes reading).
Prints the median of the runs of each, their ratio, and the largest difference over the reported fields.

Usage: python3 tools/bench_eval.py --trackeval /tmp/trackeval --bin build/apps/depthmot-eval
       [--frames 2000] [--objects 100] [--runs 3] [--work /tmp/depthmot_bench_eval] [--json FILE]
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np

np.float = float  # TrackEval still uses the aliases removed in numpy 1.24
np.int = int
np.bool = bool

FIELDS = ['HOTA', 'DetA', 'AssA', 'DetRe', 'DetPr', 'AssRe', 'AssPr', 'LocA', 'MOTA', 'MOTP', 'MODA',
          'CLR_TP', 'CLR_FN', 'CLR_FP', 'IDSW', 'MT', 'PT', 'ML', 'Frag', 'IDF1', 'IDR', 'IDP', 'IDTP', 'IDFN',
          'IDFP']


def write_sequence(root, frames, objects, seed):
    rng = np.random.default_rng(seed)
    seq = 'SYN-%05d-%03d' % (frames, objects)
    gt_dir = os.path.join(root, 'gt', seq)
    os.makedirs(os.path.join(gt_dir, 'gt'))
    res_dir = os.path.join(root, 'trackers', 'T', 'data')
    os.makedirs(res_dir)
    with open(os.path.join(gt_dir, 'seqinfo.ini'), 'w') as f:
        f.write('[Sequence]\nname=%s\nimDir=img1\nframeRate=30\nseqLength=%d\nimWidth=1920\nimHeight=1080\n'
                'imExt=.jpg\n' % (seq, frames))
    pos = rng.uniform([0, 0], [1800, 900], (objects, 2))
    vel = rng.normal(0, 2, (objects, 2))
    size = np.stack([rng.uniform(20, 60, objects), rng.uniform(50, 150, objects)], 1)
    trk_id = np.arange(objects) + 1
    next_id = objects + 1
    gt_lines, res_lines = [], []
    for f in range(1, frames + 1):
        pos += vel
        out = (pos[:, 0] < -50) | (pos[:, 0] > 1900) | (pos[:, 1] < -50) | (pos[:, 1] > 1000)
        vel[out] *= -1
        if rng.random() < 0.02:  # an id swap between two random tracks
            a, b = rng.choice(objects, 2, replace=False)
            trk_id[a], trk_id[b] = trk_id[b], trk_id[a]
        if rng.random() < 0.01:  # a track breaks and restarts with a new id
            trk_id[rng.integers(objects)] = next_id
            next_id += 1
        for i in range(objects):
            x, y = pos[i]
            w, h = size[i]
            gt_lines.append('%d,%d,%.2f,%.2f,%.2f,%.2f,1,1,1\n' % (f, i + 1, x, y, w, h))
            if rng.random() < 0.05:
                continue
            j = rng.normal(0, 2, 4)
            res_lines.append('%d,%d,%.2f,%.2f,%.2f,%.2f,1,-1,-1,-1\n' % (f, trk_id[i], x + j[0], y + j[1],
                                                                       w + j[2], h + j[3]))
        for k in range(rng.poisson(2)):
            res_lines.append('%d,%d,%.2f,%.2f,40,100,1,-1,-1,-1\n' % (f, next_id, *rng.uniform(0, 1800, 2)))
            next_id += 1
    with open(os.path.join(gt_dir, 'gt', 'gt.txt'), 'w') as f:
        f.writelines(gt_lines)
    with open(os.path.join(res_dir, seq + '.txt'), 'w') as f:
        f.writelines(res_lines)
    return seq, len(gt_lines), len(res_lines)


def run_trackeval(trackeval_src, root, seq, frames):
    sys.path.insert(0, trackeval_src)
    import trackeval
    eval_cfg = {'USE_PARALLEL': False, 'PRINT_RESULTS': False, 'PRINT_CONFIG': False, 'TIME_PROGRESS': False,
                'OUTPUT_SUMMARY': False, 'OUTPUT_DETAILED': False, 'PLOT_CURVES': False, 'LOG_ON_ERROR': None,
                'BREAK_ON_ERROR': True}
    ds_cfg = {'GT_FOLDER': os.path.join(root, 'gt'), 'TRACKERS_FOLDER': os.path.join(root, 'trackers'),
              'OUTPUT_FOLDER': os.path.join(root, 'out'), 'TRACKERS_TO_EVAL': ['T'], 'BENCHMARK': 'MOT17',
              'SPLIT_TO_EVAL': 'train', 'SKIP_SPLIT_FOL': True, 'SEQ_INFO': {seq: frames}, 'DO_PREPROC': False,
              'PRINT_CONFIG': False}
    metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR({'PRINT_CONFIG': False}),
               trackeval.metrics.Identity({'PRINT_CONFIG': False})]
    t0 = time.perf_counter()
    res, _ = trackeval.Evaluator(eval_cfg).evaluate([trackeval.datasets.MotChallenge2DBox(ds_cfg)], metrics)
    seconds = time.perf_counter() - t0
    r = res['MotChallenge2DBox']['T'][seq]['pedestrian']
    flat = {}
    for fam in r.values():
        for k, v in fam.items():
            flat[k] = float(np.mean(v)) if isinstance(v, np.ndarray) else float(v)
    return seconds, flat


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--trackeval', default='/tmp/trackeval')
    ap.add_argument('--bin', default='build/apps/depthmot-eval')
    ap.add_argument('--frames', type=int, default=2000)
    ap.add_argument('--objects', type=int, default=100)
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--work', default='/tmp/depthmot_bench_eval')
    ap.add_argument('--json')
    a = ap.parse_args()
    if os.path.isdir(a.work):
        shutil.rmtree(a.work)
    seq, n_gt, n_res = write_sequence(a.work, a.frames, a.objects, 7)
    print('sequence %s: %d gt rows, %d tracker rows' % (seq, n_gt, n_res))

    ours, theirs = [], []
    out_json = os.path.join(a.work, 'ours.json')
    for r in range(a.runs):
        t0 = time.perf_counter()
        subprocess.run([a.bin, '--gt-root', os.path.join(a.work, 'gt'), '--res-root',
                        os.path.join(a.work, 'trackers', 'T', 'data'), '--json', out_json], check=True,
                       stdout=subprocess.DEVNULL)
        ours.append(time.perf_counter() - t0)
        seconds, official = run_trackeval(a.trackeval, a.work, seq, a.frames)
        theirs.append(seconds)
        print('run %d: depthmot-eval %.3f s, TrackEval %.2f s' % (r + 1, ours[-1], theirs[-1]))
    with open(out_json) as f:
        mine = json.load(f)[seq]
    worst = max(abs(float(mine[k]) - official[k]) for k in FIELDS)
    med_ours, med_theirs = float(np.median(ours)), float(np.median(theirs))
    print('median: depthmot-eval %.3f s, TrackEval %.2f s, ratio %.1fx; max |difference| over %d fields: %.3g'
          % (med_ours, med_theirs, med_theirs / med_ours, len(FIELDS), worst))
    print('HOTA %.6f MOTA %.6f IDF1 %.6f (TrackEval %.6f %.6f %.6f)' % (
        mine['HOTA'], mine['MOTA'], mine['IDF1'], official['HOTA'], official['MOTA'], official['IDF1']))
    if a.json:
        with open(a.json, 'w') as f:
            json.dump({'frames': a.frames, 'objects': a.objects, 'ours_s': ours, 'trackeval_s': theirs,
                       'ratio': med_theirs / med_ours, 'max_abs_diff': worst}, f, indent=1)


if __name__ == '__main__':
    main()
