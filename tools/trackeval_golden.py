#!/usr/bin/env python3
"""Golden fixtures for the TrackEval-identical metrics (tracker/eval, tests/test_eval_metrics.cpp).

Writes small MOTChallenge-format cases to tests/fixtures/eval/<case>/ (gt.txt `frame,id,x,y,w,h,conf,1,1`,
tracker.txt `frame,id,x,y,w,h,conf,-1,-1,-1`, seqinfo.ini with seqLength), runs the official TrackEval
(MotChallenge2DBox, DO_PREPROC False, metrics HOTA CLEAR Identity) in-process on all of them from a
temporary folder layout, and writes <case>/expected.json plus COMBINED/expected.json (TrackEval's
COMBINED_SEQ over all cases, combined in sorted case order, as TrackEval does).

expected.json is a flat object: TrackEval's scalar summary fields (array fields as np.mean over the 19 alphas)
and extra CLEAR fields, then every per-alpha array as "<field>@alpha". Floats are written with repr().

COMBINED/cases.txt lists the case names in that order.

Usage: python3 tools/trackeval_golden.py [--trackeval /tmp/trackeval] [--out tests/fixtures/eval]
where --trackeval is an exported copy of JonathonLuiten/TrackEval (12c8791), e.g.
  git --git-dir=<mirror> archive HEAD | tar -x -C /tmp/trackeval
The --out directory is deleted and rewritten. Deterministic. With --random N [--seed S] it writes N random
stress sequences in the same layout instead (for a one-off comparison outside the repo: build
tests/test_eval_metrics.cpp with DEPTHMOT_FIXTURE_DIR pointing at the parent of --out and run its
"golden cases ..." test case).
"""
import argparse
import os
import random
import shutil
import sys
import tempfile

import numpy as np

# TrackEval still uses the aliases removed in numpy 1.24.
np.float = float
np.int = int
np.bool = bool

EPS = np.finfo('float').eps


def py_iou(a, b):
    """TrackEval's _calculate_box_ious for one xywh pair (same operation order)."""
    ax2, ay2, bx2, by2 = a[0] + a[2], a[1] + a[3], b[0] + b[2], b[1] + b[3]
    inter = max(min(ax2, bx2) - max(a[0], b[0]), 0) * max(min(ay2, by2) - max(a[1], b[1]), 0)
    a1 = (ax2 - a[0]) * (ay2 - a[1])
    a2 = (bx2 - b[0]) * (by2 - b[1])
    union = a1 + a2 - inter
    if a1 <= EPS or a2 <= EPS or union <= EPS:
        return 0.0
    return inter / union


def fmt(v):
    return repr(float(v)) if not float(v).is_integer() else str(int(v))


# ----------------------------------------------------------------------------------------------------------
# Cases: name -> (seq_length, gt rows, tracker rows); a row is (frame, id, x, y, w, h, conf)

def moving_box(i, f, w=40.0, h=80.0):
    return [20.0 + 90.0 * i + 3.0 * f, 30.0 + 2.0 * f, w, h]


def case_perfect():
    gt, trk = [], []
    for f in range(1, 9):
        for i in range(3):
            b = moving_box(i, f)
            gt.append([f, i + 1] + b + [1])
            trk.append([f, 5 + 2 * i] + b + [0.9])
    return 8, gt, trk


def jittered(rng, b, amp):
    return [round(b[0] + rng.uniform(-amp, amp), 2), round(b[1] + rng.uniform(-amp, amp), 2),
            round(b[2] * rng.uniform(0.85, 1.15), 2), round(b[3] * rng.uniform(0.85, 1.15), 2)]


def case_jitter():
    rng = random.Random(1)
    gt, trk = [], []
    for f in range(1, 11):
        for i in range(4):
            b = moving_box(i, f)
            gt.append([f, i + 1] + b + [1])
            trk.append([f, 10 + i] + jittered(rng, b, 6.0) + [round(rng.uniform(0.3, 1), 3)])
    return 10, gt, trk


def case_misses():
    rng = random.Random(2)
    gt, trk = [], []
    for f in range(1, 13):
        for i in range(4):
            b = moving_box(i, f)
            # conf 0 rows are dropped by TrackEval, -1 kept, 0.5 -> int 0 -> dropped.
            conf = {(3, 1): 0, (4, 2): -1, (5, 3): 0.5}.get((f, i), 1)
            gt.append([f, i + 1] + b + [conf])
            if rng.random() < 0.3:
                continue
            trk.append([f, i + 1] + jittered(rng, b, 3.0) + [0.8])
    return 12, gt, trk


def case_false_positives():
    rng = random.Random(3)
    gt, trk = [], []
    for f in range(1, 9):
        for i in range(3):
            b = moving_box(i, f)
            gt.append([f, i + 1] + b + [1])
            trk.append([f, i + 1] + jittered(rng, b, 2.0) + [0.9])
        # far away FPs and near misses (IoU < 0.5, but > 0 so HOTA's low alphas see them)
        trk.append([f, 50] + [500.0 + rng.uniform(0, 50), 400.0, 30.0, 60.0] + [0.4])
        b = moving_box(1, f)
        trk.append([f, 60 + f % 2, round(b[0] + 25.0, 2), b[1], 40.0, 80.0, 0.3])
    return 8, gt, trk


def case_id_swaps():
    gt, trk = [], []
    for f in range(1, 11):
        a = [10.0 + 8.0 * f, 50.0, 40.0, 80.0]
        b = [90.0 - 8.0 * f + 0.5, 52.0, 40.0, 80.0]
        gt.append([f, 1] + a + [1])
        gt.append([f, 2] + b + [1])
        ja = [a[0] + 1.0, a[1] - 1.0, a[2], a[3]]
        jb = [b[0] - 1.5, b[1] + 0.5, b[2], b[3]]
        if f <= 5:
            trk += [[f, 7] + ja + [1], [f, 8] + jb + [1]]
        else:  # the tracker swaps identities after the crossing
            trk += [[f, 8] + ja + [1], [f, 7] + jb + [1]]
        if f == 8:  # and a third id briefly takes over gt 1
            trk[-2][1] = 9
    return 10, gt, trk


def case_fragments():
    gt, trk = [], []
    for f in range(1, 13):
        b = moving_box(0, f)
        c = moving_box(2, f)
        gt.append([f, 1] + b + [1])
        gt.append([f, 2] + c + [1])
        if f not in (4, 5, 9):
            trk.append([f, 3 if f < 8 else 4] + [b[0] + 1.0, b[1], b[2], b[3]] + [1])
        if f % 3 != 0:
            trk.append([f, 5] + [c[0], c[1] + 2.0, c[2], c[3]] + [1])
    return 12, gt, trk


def case_crowd():
    rng = random.Random(7)
    n = 12
    base = [[100.0 + rng.uniform(0, 60), 100.0 + rng.uniform(0, 40), rng.uniform(30, 45), rng.uniform(70, 90)]
            for _ in range(n)]
    gt, trk = [], []
    perm = list(range(n))
    for f in range(1, 7):
        if f == 4:  # even-indexed tracks exchange their tracker ids
            evens = perm[0::2]
            rng.shuffle(evens)
            perm[0::2] = evens
        for i in range(n):
            b = [round(base[i][0] + 1.5 * f, 2), round(base[i][1] + 0.5 * f, 2), round(base[i][2], 2),
                 round(base[i][3], 2)]
            gt.append([f, i + 1] + b + [1])
            if rng.random() < 0.1:
                continue
            tid = 100 + (perm[i] if i % 2 == 0 else i)
            trk.append([f, tid] + jittered(rng, b, 4.0) + [0.7])
        trk.append([f, 300 + f] + [round(120 + rng.uniform(0, 40), 2), 120.0, 35.0, 80.0] + [0.2])
    return 6, gt, trk


def case_tiny_boxes():
    gt, trk = [], []
    for f in range(1, 5):
        gt.append([f, 1, 10.0, 10.0, 2.0, 2.0, 1])
        trk.append([f, 1, 10.5, 10.0, 2.0, 2.0, 1])  # IoU 0.6
        gt.append([f, 2, 50.0, 50.0, 0.5, 0.5, 1])
        trk.append([f, 2, 50.0, 50.1, 0.5, 0.5, 1])
        gt.append([f, 3, 80.0, 80.0, 1e-9, 1e-9, 1])  # area <= eps: IoU 0 even with itself
        trk.append([f, 3, 80.0, 80.0, 1e-9, 1e-9, 1])
        gt.append([f, 4, 120.0, 120.0, 0.0, 5.0, 1])  # zero width
        trk.append([f, 4, 120.0, 120.0, 0.0, 5.0, 1])
        trk.append([f, 5, 120.0, 120.0, 3.0, 5.0, 1])
        gt.append([f, 5, 200.0, 200.0, 1e-7, 1e-7, 1])  # area 1e-14 > eps
        trk.append([f, 6, 200.0, 200.0, 1e-7, 1.2e-7, 1])
    return 4, gt, trk


def search_box(target, pred, dx):
    """First decimal gt box (x >= dx) whose (x, y, w, target * h) partner has an IoU satisfying pred."""
    for xi in range(1, 4000):
        x, y = xi * 0.37 % 97 + 0.01, xi * 0.13 % 53 + 0.03
        w, h = 10.0 + (xi % 17) * 0.1, 7.0 + (xi % 23) * 0.3
        x, y, w, h = (round(v, 2) for v in (x + dx, y, w, h))
        v = py_iou([x, y, w, h], [x, y, w, round(target * h, 2)])
        if pred(v):
            return [x, y, w, h], [x, y, w, round(target * h, 2)], v
    raise RuntimeError('no box found')


def case_iou_thresholds():
    gt, trk = [], []
    below = np.nextafter(0.5, 0)
    # 1 ulp below 0.5: CLEAR/HOTA match (>= 0.5 - eps), Identity not (>= 0.5)
    g1, t1, v1 = search_box(2.0, lambda v: v == below, 200.0)
    # a few ulp below 0.5 - eps: no match anywhere
    g2, t2, v2 = search_box(2.0, lambda v: 0.5 - 1e-12 < v < 0.5 - EPS, 400.0)
    g3, t3, v3 = search_box(2.0, lambda v: v > 0.5, 600.0)  # 1+ ulp above
    assert v1 < 0.5 <= v1 + EPS and v2 < 0.5 - EPS, (v1, v2)
    for f in range(1, 4):
        gt.append([f, 1, 0.0, 0.0, 10.0, 10.0, 1])
        trk.append([f, 1, 0.0, 0.0, 10.0, 20.0, 1])  # IoU exactly 0.5
        for k, (g, t) in enumerate(((g1, t1), (g2, t2), (g3, t3))):
            gt.append([f, 2 + k] + g + [1])
            trk.append([f, 2 + k] + t + [1])
        # IoU k / 20 at the HOTA alphas (8 of them are 1 ulp above k / 20)
        for k in (3, 7, 10, 12, 13, 14, 15, 17, 18, 19):
            gt.append([f, 10 + k, 1000.0 + 100.0 * k, 0.0, 10.0, 20.0, 1])
            trk.append([f, 10 + k, 1000.0 + 100.0 * k, 0.0, 10.0, float(k) + (f - 2) * 1e-13, 1])
    for rg, rt in zip(gt, trk):  # the shifted boxes must keep the searched IoU values
        if rg[1] in (2, 3, 4):
            assert py_iou(rg[2:6], rt[2:6]) == (v1, v2, v3)[rg[1] - 2]
    return 3, gt, trk


def case_empty_tracker():
    gt = [[f, i + 1] + moving_box(i, f) + [1] for f in range(1, 5) for i in range(2)]
    return 5, gt, []


def case_empty_gt():
    trk = [[f, i + 1] + moving_box(i, f) + [1] for f in range(1, 4) for i in range(2)]
    return 4, [], trk


def case_frames_without_gt():
    gt, trk = [], []
    for f in range(1, 10):
        for i in range(2):
            b = moving_box(i, f)
            if f not in (3, 4, 8):
                gt.append([f, i + 1] + b + [1])
            trk.append([f, i + 1 if f < 6 else i + 3] + [b[0] + 2.0, b[1] + 1.0, b[2], b[3]] + [1])
    return 10, gt, trk


def case_frames_without_predictions():
    # gt 1 is matched to X (id 1) at frame 1, frames 2-3 have no predictions; at frame 4 X and Y both
    # overlap gt 1 and Y has the higher IoU: CLEAR keeps X because the previous-frame state survives.
    gt, trk = [], []
    for f in range(1, 9):
        a = [100.0 + f, 100.0, 40.0, 80.0]
        gt.append([f, 1] + a + [1])
        gt.append([f, 2, 400.0, 100.0 + f, 40.0, 80.0, 1])
        if f in (2, 3, 6):
            continue
        trk.append([f, 1] + [a[0] + 6.0, a[1], a[2], a[3]] + [1])
        if f >= 4:
            trk.append([f, 2] + [a[0] + 1.0, a[1] + 1.0, a[2], a[3]] + [1])
            trk.append([f, 3, 400.0, 101.0 + f, 40.0, 80.0, 1])
    return 9, gt, trk


def case_max_iou_not_cardinality():
    # Frame 1: gt A matched to X. Frame 2: X overlaps A and B (both >= 0.5), Y overlaps only A.
    # Maximising 1000 * continuity + IoU keeps A-X (1 match) instead of A-Y + B-X (2 matches).
    gt, trk = [], []
    gt.append([1, 1, 0.0, 0.0, 10.0, 10.0, 1])
    trk.append([1, 1, 0.0, 0.0, 10.0, 10.0, 1])
    gt += [[2, 1, 0.0, 0.0, 10.0, 10.0, 1], [2, 2, 1.2, 0.0, 10.0, 10.0, 1]]
    trk += [[2, 1, 0.5, 0.0, 10.0, 10.0, 1], [2, 2, -3.0, 0.0, 10.0, 10.0, 1]]
    gt += [[3, 1, 0.0, 0.0, 10.0, 10.0, 1], [3, 2, 1.2, 0.0, 10.0, 10.0, 1]]
    trk += [[3, 1, 0.4, 0.0, 10.0, 10.0, 1], [3, 2, -3.1, 0.0, 10.0, 10.0, 1]]
    return 3, gt, trk


def case_gt_missing_frame():
    gt, trk = [], []
    for f in range(1, 9):
        for i in range(2):
            b = moving_box(i, f)
            if not (i == 0 and f == 4):
                gt.append([f, i + 1] + b + [1])
            trk.append([f, 20 + i] + [b[0] + 1.0, b[1] - 1.0, b[2], b[3]] + [1])
    return 8, gt, trk


def make_random_case(seed):
    """Random stress sequence (only with --random; not part of the committed fixtures)."""
    rng = random.Random(seed)
    n_frames = rng.randint(15, 50)
    n_gt = rng.randint(3, 20)
    gt, trk = [], []
    next_tid = [1]
    for g in range(n_gt):
        start = rng.randint(1, n_frames)
        end = rng.randint(start, n_frames)
        x, y = rng.uniform(0, 300), rng.uniform(0, 200)
        w, h = rng.uniform(8, 60), rng.uniform(16, 120)
        vx, vy = rng.uniform(-4, 4), rng.uniform(-3, 3)
        tid = next_tid[0]
        next_tid[0] += 1
        for f in range(start, end + 1):
            x, y = x + vx, y + vy
            b = [round(x, 3), round(y, 3), round(w, 3), round(h, 3)]
            if rng.random() > 0.05:
                gt.append([f, g + 1] + b + [1 if rng.random() > 0.05 else 0])
            if rng.random() < 0.15:
                continue
            if rng.random() < 0.04:  # identity switch
                tid = next_tid[0]
                next_tid[0] += 1
            amp = rng.choice([0.5, 2.0, 6.0])
            trk.append([f, tid] + jittered_3(rng, b, amp) + [round(rng.random(), 3)])
    for _ in range(rng.randint(0, 3 * n_frames)):
        f = rng.randint(1, n_frames)
        box = [round(rng.uniform(0, 300), 3), round(rng.uniform(0, 200), 3), round(rng.uniform(8, 60), 3),
               round(rng.uniform(16, 120), 3)]
        trk.append([f, 10000 + next_tid[0]] + box + [0.1])
        next_tid[0] += 1
    for f in rng.sample(range(1, n_frames + 1), k=min(2, n_frames)):
        trk = [r for r in trk if r[0] != f] if rng.random() < 0.5 else trk
        gt = [r for r in gt if r[0] != f] if rng.random() < 0.3 else gt
    return n_frames + rng.randint(0, 2), gt, trk


def jittered_3(rng, b, amp):
    return [round(b[0] + rng.uniform(-amp, amp), 3), round(b[1] + rng.uniform(-amp, amp), 3),
            round(b[2] * rng.uniform(0.85, 1.15), 3), round(b[3] * rng.uniform(0.85, 1.15), 3)]


CASES = {
    'perfect': case_perfect,
    'jitter': case_jitter,
    'misses': case_misses,
    'false_positives': case_false_positives,
    'id_swaps': case_id_swaps,
    'fragments': case_fragments,
    'crowd': case_crowd,
    'tiny_boxes': case_tiny_boxes,
    'iou_thresholds': case_iou_thresholds,
    'empty_tracker': case_empty_tracker,
    'empty_gt': case_empty_gt,
    'frames_without_gt': case_frames_without_gt,
    'frames_without_predictions': case_frames_without_predictions,
    'max_iou_not_cardinality': case_max_iou_not_cardinality,
    'gt_missing_frame': case_gt_missing_frame,
}


def write_case(folder, seq_len, gt, trk):
    os.makedirs(folder, exist_ok=True)
    # rows grouped by frame, otherwise in generation order (ids not sorted within a frame)
    gt = sorted(gt, key=lambda r: r[0])
    trk = sorted(trk, key=lambda r: r[0])
    with open(os.path.join(folder, 'gt.txt'), 'w') as fp:
        for r in gt:
            fp.write(','.join([str(r[0]), str(r[1])] + [fmt(v) for v in r[2:7]] + ['1', '1']) + '\n')
    with open(os.path.join(folder, 'tracker.txt'), 'w') as fp:
        for r in trk:
            fp.write(','.join([str(r[0]), str(r[1])] + [fmt(v) for v in r[2:7]] + ['-1', '-1', '-1']) + '\n')
    with open(os.path.join(folder, 'seqinfo.ini'), 'w') as fp:
        fp.write('[Sequence]\nname=%s\nseqLength=%d\n' % (os.path.basename(folder), seq_len))


def flatten(res):
    """Flat dict of TrackEval's results for one sequence (pedestrian class)."""
    import trackeval
    metrics = {'HOTA': trackeval.metrics.HOTA, 'CLEAR': trackeval.metrics.CLEAR,
               'Identity': trackeval.metrics.Identity}
    out = {}
    for name, cls in metrics.items():
        r = res[name]
        m = cls({'PRINT_CONFIG': False}) if name != 'HOTA' else cls()
        for h in m.summary_fields:
            if h in m.float_array_fields:
                out[h] = float(np.mean(r[h]))
            elif h in m.float_fields:
                out[h] = float(r[h])
            else:
                out[h] = int(r[h])
        if name == 'CLEAR':
            for h in ('CLR_F1', 'FP_per_frame', 'MOTAL', 'MOTP_sum'):
                out[h] = float(r[h])
            out['CLR_Frames'] = int(r['CLR_Frames'])
        for h in m.float_array_fields:
            out[h + '@alpha'] = [float(v) for v in r[h]]
        for h in m.integer_array_fields:
            out[h + '@alpha'] = [int(v) for v in r[h]]
    return out


def write_expected(path, flat):
    lines = []
    for k, v in flat.items():
        if isinstance(v, list):
            val = '[' + ', '.join(repr(x) for x in v) + ']'
        else:
            val = repr(v)
        lines.append('  "%s": %s' % (k, val))
    with open(path, 'w') as fp:
        fp.write('{\n' + ',\n'.join(lines) + '\n}\n')


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument('--trackeval', default='/tmp/trackeval')
    ap.add_argument('--out', default=os.path.join(here, '..', 'tests', 'fixtures', 'eval'))
    ap.add_argument('--random', type=int, default=0,
                    help='write N random stress cases instead (use an --out outside the repo)')
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args()
    cases = CASES
    if args.random:
        cases = {'random_%03d' % i: (lambda i=i: make_random_case(args.seed * 100000 + i))
                 for i in range(args.random)}
    sys.path.insert(0, args.trackeval)
    import trackeval

    out = os.path.abspath(args.out)
    if os.path.isdir(out):
        shutil.rmtree(out)
    os.makedirs(out)
    seq_info = {}
    for name, fn in cases.items():
        seq_len, gt, trk = fn()
        write_case(os.path.join(out, name), seq_len, gt, trk)
        seq_info[name] = seq_len

    with tempfile.TemporaryDirectory() as tmp:
        for name in cases:
            os.makedirs(os.path.join(tmp, 'gt', name, 'gt'))
            shutil.copy(os.path.join(out, name, 'gt.txt'), os.path.join(tmp, 'gt', name, 'gt', 'gt.txt'))
            os.makedirs(os.path.join(tmp, 'trackers', 'T', 'data'), exist_ok=True)
            shutil.copy(os.path.join(out, name, 'tracker.txt'), os.path.join(tmp, 'trackers', 'T', 'data',
                                                                               name + '.txt'))
        eval_cfg = {'USE_PARALLEL': False, 'PRINT_RESULTS': False, 'PRINT_CONFIG': False,
                    'TIME_PROGRESS': False, 'OUTPUT_SUMMARY': False, 'OUTPUT_DETAILED': False,
                    'PLOT_CURVES': False, 'LOG_ON_ERROR': None, 'BREAK_ON_ERROR': True}
        ds_cfg = {'GT_FOLDER': os.path.join(tmp, 'gt'), 'TRACKERS_FOLDER': os.path.join(tmp, 'trackers'),
                  'OUTPUT_FOLDER': os.path.join(tmp, 'out'), 'TRACKERS_TO_EVAL': ['T'], 'BENCHMARK': 'MOT17',
                  'SPLIT_TO_EVAL': 'train', 'SKIP_SPLIT_FOL': True, 'SEQ_INFO': dict(seq_info),
                  'DO_PREPROC': False, 'PRINT_CONFIG': False}
        metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR({'PRINT_CONFIG': False}),
                   trackeval.metrics.Identity({'PRINT_CONFIG': False})]
        evaluator = trackeval.Evaluator(eval_cfg)
        res, msg = evaluator.evaluate([trackeval.datasets.MotChallenge2DBox(ds_cfg)], metrics)
        res = res['MotChallenge2DBox']['T']
        for name in cases:
            write_expected(os.path.join(out, name, 'expected.json'), flatten(res[name]['pedestrian']))
        os.makedirs(os.path.join(out, 'COMBINED'))
        write_expected(os.path.join(out, 'COMBINED', 'expected.json'),
                       flatten(res['COMBINED_SEQ']['pedestrian']))
        with open(os.path.join(out, 'COMBINED', 'cases.txt'), 'w') as fp:
            fp.write('\n'.join(sorted(cases)) + '\n')
    for name in sorted(cases):
        r = flatten(res[name]['pedestrian'])
        print('%-28s HOTA %.4f MOTA %.4f IDF1 %.4f TP %d FP %d FN %d IDSW %d Frag %d' % (
            name, r['HOTA'], r['MOTA'], r['IDF1'], r['CLR_TP'], r['CLR_FP'], r['CLR_FN'], r['IDSW'],
            r['Frag']))


if __name__ == '__main__':
    main()
