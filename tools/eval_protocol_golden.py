#!/usr/bin/env python3
"""Expected values of depthmot-eval's protocols from the official TrackEval (tests/test_eval_io.cpp).

Reads the committed synthetic cases in tests/fixtures/eval_protocols/ and writes beside them:
* mot_expected.json / mot_preproc_expected.json: TrackEval's MotChallenge2DBox on mot_gt/ + mot_res/
  (DO_PREPROC False / True), per sequence and COMBINED;
* visdrone/expected.json: the VisDrone per-class evaluation as TrackEval users run it: for each evaluated
  class (1 pedestrian, 4 car, 5 van, 6 truck, 9 bus) the rows of that category as a MotChallenge2DBox
  sequence (COMBINED over the sequences), then TrackEval's combine_classes_class_averaged /
  combine_classes_det_averaged over the classes. These cases have no ignore regions (tested by hand cases).
Summary fields as in depthmot-eval's JSON (array fields as the mean over the alphas).

Usage: python3 tools/eval_protocol_golden.py [--trackeval /tmp/trackeval]
(an exported copy of JonathonLuiten/TrackEval: git --git-dir=<mirror> archive HEAD | tar -x -C /tmp/trackeval)
"""
import argparse
import json
import os
import sys
import tempfile

import numpy as np

np.float = float  # TrackEval still uses the aliases removed in numpy 1.24
np.int = int
np.bool = bool

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'tests', 'fixtures', 'eval_protocols')
CLASSES = {1: 'pedestrian', 4: 'car', 5: 'van', 6: 'truck', 9: 'bus'}


def summary(m):
    d = {}
    for k in ['HOTA', 'DetA', 'AssA', 'DetRe', 'DetPr', 'AssRe', 'AssPr', 'LocA']:
        d[k] = float(np.mean(m['HOTA'][k]))
    for k in ['MOTA', 'MOTP', 'MODA', 'CLR_TP', 'CLR_FN', 'CLR_FP', 'IDSW', 'MT', 'PT', 'ML', 'Frag']:
        d[k] = float(m['CLEAR'][k])
    for k in ['IDF1', 'IDR', 'IDP', 'IDTP', 'IDFN', 'IDFP']:
        d[k] = float(m['Identity'][k])
    return d


def evaluate(trackeval, gt_folder, trk_folder, seq_info, preproc):
    ec = trackeval.Evaluator.get_default_eval_config()
    ec.update({'PRINT_RESULTS': False, 'PRINT_CONFIG': False, 'OUTPUT_SUMMARY': False, 'OUTPUT_DETAILED': False,
               'PLOT_CURVES': False, 'TIME_PROGRESS': False, 'USE_PARALLEL': False, 'DISPLAY_LESS_PROGRESS': True})
    dc = trackeval.datasets.MotChallenge2DBox.get_default_dataset_config()
    dc.update({'GT_FOLDER': gt_folder, 'TRACKERS_FOLDER': trk_folder, 'TRACKERS_TO_EVAL': ['T'],
               'SKIP_SPLIT_FOL': True, 'SEQ_INFO': seq_info, 'DO_PREPROC': preproc, 'PRINT_CONFIG': False,
               'OUTPUT_FOLDER': os.path.join(trk_folder, 'out')})
    metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR(), trackeval.metrics.Identity()]
    res, _ = trackeval.Evaluator(ec).evaluate([trackeval.datasets.MotChallenge2DBox(dc)], metrics)
    return res['MotChallenge2DBox']['T'], metrics


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--trackeval', default='/tmp/trackeval')
    a = ap.parse_args()
    sys.path.insert(0, a.trackeval)
    import trackeval

    seqs = sorted(os.listdir(os.path.join(HERE, 'mot_gt')))
    with tempfile.TemporaryDirectory() as tmp:
        os.makedirs(os.path.join(tmp, 'T', 'data'))
        for s in seqs:
            with open(os.path.join(HERE, 'mot_res', s + '.txt')) as f, \
                    open(os.path.join(tmp, 'T', 'data', s + '.txt'), 'w') as g:
                g.write(f.read())
        for preproc, name in [(False, 'mot_expected.json'), (True, 'mot_preproc_expected.json')]:
            res, _ = evaluate(trackeval, os.path.join(HERE, 'mot_gt'), tmp, {s: None for s in seqs}, preproc)
            out = {('COMBINED' if k == 'COMBINED_SEQ' else k): summary(v['pedestrian']) for k, v in res.items()}
            with open(os.path.join(HERE, name), 'w') as f:
                json.dump(out, f, indent=1, sort_keys=True)

    vd = os.path.join(HERE, 'visdrone')
    with open(os.path.join(vd, 'lens.json')) as f:
        lens = json.load(f)
    per_class, metrics = {}, None
    with tempfile.TemporaryDirectory() as tmp:
        for c, n in CLASSES.items():
            root = os.path.join(tmp, n)
            for s in lens:
                os.makedirs(os.path.join(root, 'gt', s, 'gt'))
                os.makedirs(os.path.join(root, 'trk', 'T', 'data'), exist_ok=True)
                gt = [l.split(',') for l in open(os.path.join(vd, 'annotations', s + '.txt')).read().split()]
                tr = [l.split(',') for l in open(os.path.join(vd, 'res', s + '.txt')).read().split()]
                with open(os.path.join(root, 'gt', s, 'gt', 'gt.txt'), 'w') as f:
                    f.write(''.join(','.join(r[:6]) + ',1,1,1\n' for r in gt if int(r[7]) == c))
                with open(os.path.join(root, 'trk', 'T', 'data', s + '.txt'), 'w') as f:
                    f.write(''.join(','.join(r[:7]) + ',-1,-1,-1\n' for r in tr if int(r[7]) == c))
            res, metrics = evaluate(trackeval, os.path.join(root, 'gt'), os.path.join(root, 'trk'), dict(lens),
                                    False)
            per_class[n] = res['COMBINED_SEQ']['pedestrian']
    out = {n: summary(m) for n, m in per_class.items()}
    for tag, fn in [('cls_comb_cls_av', 'combine_classes_class_averaged'),
                    ('cls_comb_det_av', 'combine_classes_det_averaged')]:
        m = {}
        for met, name in zip(metrics, ['HOTA', 'CLEAR', 'Identity']):
            m[name] = getattr(met, fn)({n: per_class[n][name] for n in per_class})
        out[tag] = summary(m)
    with open(os.path.join(vd, 'expected.json'), 'w') as f:
        json.dump(out, f, indent=1, sort_keys=True)
    print('wrote', os.path.join(HERE, 'mot_expected.json'), os.path.join(HERE, 'mot_preproc_expected.json'),
          os.path.join(vd, 'expected.json'))


if __name__ == '__main__':
    main()
