#!/usr/bin/python3
"""PyTorch twin of `depthmot-bench layers`, and a side-by-side comparison of two result files.

  /usr/bin/python3 tools/bench_torch.py layers [--threads N] [--json FILE] [--runs R] [--filter SUBSTR]
  /usr/bin/python3 tools/bench_torch.py compare OURS.json THEIRS.json
  /usr/bin/python3 tools/bench_torch.py best RUN1.json RUN2.json ... [--json BEST.json]
  /usr/bin/python3 tools/bench_torch.py model [--arch A] [--input-size WxH] [--batch B] [--backward | --train-step]
                                              [--dcn torchvision|conv3x3] [--threads N] [--runs R] [--json FILE]

`layers` times the same rows as apps/bench/layers.cpp (same shapes, FLOP counting, table and JSON format):
forward under torch.no_grad() and forward+backward (y.backward(g) with a random cotangent; weight and bias
gradients, plus the input gradient except for the rows marked *), each the median of R >= 7 runs after 3
warm-up runs. GFLOP/s = 2 x MACs / median time; forward+backward counts 3x the forward FLOPs (2x for *).
The DCN row runs FairMOT's DCN (offset/mask conv, chunk, cat, sigmoid, torchvision.ops.deform_conv2d) and
counts the MACs of the main deformable conv only.

PyTorch must run with GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=68719476736, or
glibc hands big blocks back to the kernel on free and every run pays fresh page faults (~10 us per 4 KiB
page here); the script re-executes itself with it when it is missing.

`model` is the twin of `depthmot-bench model`: a whole network's forward, forward+backward, or (DepthMOT)
training step, with torchvision's DCN or every DCN replaced by a 3x3 convolution.

`best` merges repeated runs of one framework (per row, the lowest median), for noisy machines.
`compare` prints a Markdown table of both files' milliseconds and the speedup of the first over the second
(their time / our time: above 1 means the first is faster).
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

TUNABLES = "glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=68719476736"
WARMUP = 3
MIN_RUNS = 7

# name, kind, cin, cout, k, stride, pad, groups, bias, input_grad, h, w  (as kLayers in apps/bench/layers.cpp)
LAYERS = [
    ("base 3->16 7x7 s1", "conv", 3, 16, 7, 1, 3, 1, False, False, 608, 1088),
    ("level0 16->16 3x3", "conv", 16, 16, 3, 1, 1, 1, False, True, 608, 1088),
    ("level1 16->32 3x3 s2", "conv", 16, 32, 3, 2, 1, 1, False, True, 608, 1088),
    ("32->32 3x3", "conv", 32, 32, 3, 1, 1, 1, False, True, 304, 544),
    ("level2 32->64 3x3 s2", "conv", 32, 64, 3, 2, 1, 1, False, True, 304, 544),
    ("64->64 3x3", "conv", 64, 64, 3, 1, 1, 1, False, True, 152, 272),
    ("128->128 3x3", "conv", 128, 128, 3, 1, 1, 1, False, True, 76, 136),
    ("256->256 3x3", "conv", 256, 256, 3, 1, 1, 1, False, True, 38, 68),
    ("512->512 3x3", "conv", 512, 512, 3, 1, 1, 1, False, True, 19, 34),
    ("head 64->256 3x3 +b", "conv", 64, 256, 3, 1, 1, 1, True, True, 152, 272),
    ("1x1 128->64 (root)", "conv", 128, 64, 1, 1, 0, 1, False, True, 152, 272),
    ("1x1 256->128 (id hd)", "conv", 256, 128, 1, 1, 0, 1, True, True, 152, 272),
    ("1x1 1280->512 (root5)", "conv", 1280, 512, 1, 1, 0, 1, False, True, 19, 34),
    ("convT 64 k4 s2 g64", "convT", 64, 64, 4, 2, 1, 64, False, True, 76, 136),
    ("convT 64 k8 s4 g64", "convT", 64, 64, 8, 4, 2, 64, False, True, 38, 68),
    ("R18 conv1 6->64 7x7 s2", "conv", 6, 64, 7, 2, 3, 1, False, False, 192, 640),
    ("R18 64->64 3x3", "conv", 64, 64, 3, 1, 1, 1, False, True, 48, 160),
    ("dcn 64->64 3x3", "dcn", 64, 64, 3, 1, 1, 1, True, True, 152, 272),
]
WIDTHS = [25, 6, 8, 11, 10, 15]


def out_size(kind, k, stride, pad, n):
    if kind == "convT":
        return (n - 1) * stride - 2 * pad + k
    return (n + 2 * pad - k) // stride + 1


def layer_macs(row):
    _, kind, cin, cout, k, stride, pad, groups, _, _, h, w = row
    if kind == "convT":
        return cin * h * w * (cout // groups) * k * k
    return cout * out_size(kind, k, stride, pad, h) * out_size(kind, k, stride, pad, w) * (cin // groups) * k * k


def print_row(cells):
    parts = []
    for c, (cell, width) in enumerate(zip(cells, WIDTHS)):
        parts.append(cell.ljust(width) if c == 0 else cell.rjust(width))
    print("| " + " | ".join(parts) + " |", flush=True)


def print_rule():
    print("|" + "|".join("-" * (w + 2) if c == 0 else "-" * (w + 1) + ":" for c, w in enumerate(WIDTHS)) + "|")


def print_header(title):
    print(title)
    print(
        "GFLOP/s = 2 x MACs / median time; fwd+bwd counts 3x the forward FLOPs (2x for the rows marked *, which "
        "compute no input gradient).\nThe dcn row counts the MACs of its 64->64 3x3 deformable conv only (not "
        "the 64->27 offset/mask conv nor the bilinear sampling).\n"
    )
    print_row(["layer", "GMAC", "fwd ms", "fwd GFLOP/s", "fwd+bwd ms", "fwd+bwd GFLOP/s"])
    print_rule()


def print_result(row, fwd_ms, fwdbwd_ms):
    macs = layer_macs(row)
    factor = 3.0 if row[9] else 2.0
    print_row(
        [
            row[0] + ("" if row[9] else " *"),
            f"{macs / 1e9:.3f}",
            f"{fwd_ms:.2f}",
            f"{2 * macs / (fwd_ms * 1e6):.1f}",
            f"{fwdbwd_ms:.2f}",
            f"{factor * 2 * macs / (fwdbwd_ms * 1e6):.1f}",
        ]
    )


def results_json(framework, threads, runs, rows):
    head = json.dumps({"framework": framework, "threads": threads, "runs": runs})[:-1]
    body = ",\n  ".join(json.dumps(r) for r in rows)
    return f'{head}, "rows": [\n  {body}\n]}}\n'  # one row per line


def write_atomically(path, text):
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=os.path.basename(path) + ".tmp.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def build_layer(torch, row, gen):
    """Returns (x, params, f) for one row: f(x) is the layer, params the tensors whose gradients it needs."""
    import torch.nn.functional as F

    _, kind, cin, cout, k, stride, pad, groups, bias, _, h, w = row

    def weight(shape, fan_in):  # kaiming-uniform-like, as the C++ side
        bound = 1.0 / fan_in**0.5
        return torch.rand(shape, generator=gen) * (2 * bound) - bound

    x = torch.randn(1, cin, h, w, generator=gen)
    if kind == "conv":
        fan_in = cin // groups * k * k
        wt = weight((cout, cin // groups, k, k), fan_in)
        b = weight((cout,), fan_in) if bias else None
        return x, [wt, b], lambda t: F.conv2d(t, wt, b, stride, pad, 1, groups)
    if kind == "convT":
        fan_in = cout // groups * k * k
        wt = weight((cin, cout // groups, k, k), fan_in)
        b = weight((cout,), fan_in) if bias else None
        return x, [wt, b], lambda t: F.conv_transpose2d(t, wt, b, stride, pad, 0, groups)
    from torchvision.ops import deform_conv2d

    taps = k * k
    fan_in = cin * taps
    w_om, b_om = weight((3 * taps, cin, k, k), fan_in), weight((3 * taps,), fan_in)
    wt, b = weight((cout, cin, k, k), fan_in), weight((cout,), fan_in)

    def dcn(t):  # FairMOT's DCN: conv_offset_mask -> chunk -> cat(o1, o2), sigmoid(m) -> DCNv2
        o1, o2, m = torch.chunk(F.conv2d(t, w_om, b_om, stride, pad), 3, dim=1)
        offset = torch.cat((o1, o2), dim=1)
        return deform_conv2d(t, offset, wt, b, (stride, stride), (pad, pad), mask=torch.sigmoid(m))

    return x, [w_om, b_om, wt, b], dcn


def run_layer(torch, row, runs):
    gen = torch.Generator().manual_seed(1234)
    x, params, f = build_layer(torch, row, gen)
    params = [p for p in params if p is not None]
    ms = []
    g = None
    with torch.no_grad():
        for i in range(WARMUP + runs):
            t0 = time.perf_counter()
            y = f(x)
            t1 = time.perf_counter()
            if i >= WARMUP:
                ms.append((t1 - t0) * 1e3)
            if g is None:
                g = torch.randn(y.shape, generator=gen)
            del y
    fwd_ms = statistics.median(ms)

    for p in params:
        p.requires_grad_(True)
    x.requires_grad_(row[9])
    ms = []
    for i in range(WARMUP + runs):
        for p in params + [x]:
            p.grad = None
        t0 = time.perf_counter()
        y = f(x)
        y.backward(g)
        t1 = time.perf_counter()
        if i >= WARMUP:
            ms.append((t1 - t0) * 1e3)
        del y
    if any(p.grad is None for p in params) or (row[9] and x.grad is None):
        raise RuntimeError("a gradient was not computed")
    return fwd_ms, statistics.median(ms)


def ensure_tunables():
    current = os.environ.get("GLIBC_TUNABLES", "")
    if all(t in current.split(":") for t in TUNABLES.split(":")):
        return
    env = dict(os.environ)
    env["GLIBC_TUNABLES"] = f"{current}:{TUNABLES}" if current else TUNABLES
    print(f"bench_torch.py: re-executing with GLIBC_TUNABLES={env['GLIBC_TUNABLES']}", file=sys.stderr, flush=True)
    os.execve(sys.executable, [sys.executable, os.path.abspath(__file__)] + sys.argv[1:], env)


def cmd_layers(args):
    ensure_tunables()
    import torch

    torch.set_num_threads(args.threads)
    rows = [r for r in LAYERS if args.filter in r[0]]
    if not rows:
        sys.exit(f"bench_torch.py layers: no row matches --filter {args.filter!r}")
    framework = f"pytorch {torch.__version__}"
    print_header(
        f"bench_torch.py layers ({framework}): {args.threads} threads, float32, batch 1, "
        f"median of {args.runs} runs after {WARMUP} warm-up runs"
    )
    results = []
    start = time.perf_counter()
    for i, row in enumerate(rows):
        print(f"[{i + 1}/{len(rows)}] {row[0]} ...", file=sys.stderr, flush=True)
        fwd_ms, fwdbwd_ms = run_layer(torch, row, args.runs)
        print_result(row, fwd_ms, fwdbwd_ms)
        results.append(
            {"name": row[0], "gmac": round(layer_macs(row) / 1e9, 4), "fwd_ms": round(fwd_ms, 4), "fwdbwd_ms": round(fwdbwd_ms, 4)}
        )
    print(f"done in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    if args.json:
        write_atomically(args.json, results_json(framework, args.threads, args.runs, results))
        print(f"wrote {args.json}", file=sys.stderr)


def cmd_compare(args):
    docs = []
    for path in (args.ours, args.theirs):
        with open(path) as f:
            docs.append(json.load(f))
    a, b = docs
    label = [f"{d.get('framework', os.path.basename(p))} ({d['threads']}T)" for d, p in zip(docs, (args.ours, args.theirs))]
    rows_b = {r["name"]: r for r in b["rows"]}
    print(f"A = {label[0]}, B = {label[1]}; speedup = B ms / A ms (above 1: A is faster)\n")
    print("| layer | A fwd ms | B fwd ms | fwd speedup | A fwd+bwd ms | B fwd+bwd ms | fwd+bwd speedup |")
    print("|---|---:|---:|---:|---:|---:|---:|")

    def num(v):
        return "-" if v is None else f"{v:.2f}"

    def ratio(x, y):
        return None if x is None or y is None or x <= 0 else y / x

    speedups = {"fwd_ms": [], "fwdbwd_ms": []}
    totals = {"fwd_ms": [0.0, 0.0], "fwdbwd_ms": [0.0, 0.0]}
    for ra in a["rows"]:
        rb = rows_b.get(ra["name"])
        if rb is None:
            print(f"| {ra['name']} | {num(ra['fwd_ms'])} | (missing) | - | {num(ra['fwdbwd_ms'])} | (missing) | - |")
            continue
        cells = [ra["name"]]
        for key in ("fwd_ms", "fwdbwd_ms"):
            s = ratio(ra[key], rb[key])
            cells += [num(ra[key]), num(rb[key]), "-" if s is None else f"{s:.2f}x"]
            if s is not None:
                speedups[key].append(s)
                totals[key][0] += ra[key]
                totals[key][1] += rb[key]
        print("| " + " | ".join(cells) + " |")
    cells = ["**total** (rows timed by both)"]
    for key in ("fwd_ms", "fwdbwd_ms"):
        ta, tb = totals[key]
        cells += [f"{ta:.2f}", f"{tb:.2f}", f"{tb / ta:.2f}x" if ta > 0 else "-"]
    print("| " + " | ".join(cells) + " |")
    gm = [f"{statistics.geometric_mean(speedups[k]):.2f}x" if speedups[k] else "-" for k in ("fwd_ms", "fwdbwd_ms")]
    print(f"| geometric mean of speedups | | | {gm[0]} | | | {gm[1]} |")
    missing = [r["name"] for r in b["rows"] if r["name"] not in {x["name"] for x in a["rows"]}]
    if missing:
        print(f"\nonly in B: {', '.join(missing)}")


def cmd_best(args):
    docs = []
    for path in args.files:
        with open(path) as f:
            docs.append(json.load(f))
    if len({(d.get("framework"), d["threads"]) for d in docs}) != 1:
        sys.exit("bench_torch.py best: the files differ in framework or threads")
    by_name = {r[0]: r for r in LAYERS}
    best = {}
    for d in docs:
        for r in d["rows"]:
            b = best.setdefault(r["name"], dict(r))
            for key in ("fwd_ms", "fwdbwd_ms"):
                if r.get(key) is not None and (b.get(key) is None or r[key] < b[key]):
                    b[key] = r[key]
    framework, threads = docs[0].get("framework", "?"), docs[0]["threads"]
    runs = min(d.get("runs", MIN_RUNS) for d in docs)
    print_header(f"best of {len(docs)} files ({framework}): {threads} threads, per-row minimum of the medians")
    rows = [best[name] for name in by_name if name in best]
    for r in rows:
        print_result(by_name[r["name"]], r["fwd_ms"], r["fwdbwd_ms"])
    if args.json:
        write_atomically(args.json, results_json(framework, threads, runs, rows))
        print(f"wrote {args.json}", file=sys.stderr)


MODEL_GMAC = {"fairmot-dla34": 90.16, "depthmot-dla34": 128.30}  # at 1088x608, batch 1 (as depthmot-bench)


def replace_dcn_by_conv(torch, torch_models, model):
    """The compute-bound anchor: every DCN becomes a plain 3x3 convolution with its weight and bias."""
    for module in model.modules():
        if isinstance(module, torch_models.DeformConv):
            dcn = module.conv
            conv = torch.nn.Conv2d(dcn.weight.shape[1], dcn.weight.shape[0], 3, 1, 1, bias=True)
            with torch.no_grad():
                conv.weight.copy_(dcn.weight)
                conv.bias.copy_(dcn.bias)
            module.conv = conv


def make_train_step(torch, model, batch, w, h, gen):
    """A whole DepthMOT training step as `depthmot-bench model --train-step` times it: the released
    MotDepthLoss objective restated in tools/fixtures/train_step.py (every term, tie-break noise off) on a
    fixed random batch (frames t-1, t, t+1, KITTI-average K, 16 random boxes per image), zero_grad, backward,
    clip_grad_norm_ (infinite max: the norm only), Adam lr 2e-4 over the network and both uncertainties."""
    import numpy as np

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "fixtures"))
    import det_losses as detl
    import train_step as ts

    classes = model.hm[-1].out_channels
    rng = np.random.default_rng(7)
    out_w, out_h = w // 4, h // 4
    data = {f"batch.{k}": torch.rand(batch, 3, h, w, generator=gen) for k in ("prev", "cur", "next")}
    k3 = torch.tensor([[0.58 * w, 0, 0.5 * w], [0, 1.92 * h, 0.5 * h], [0, 0, 1]])
    data["batch.K"] = k3.unsqueeze(0).repeat(batch, 1, 1)
    targets = {k: [] for k in ("hm", "ind", "reg_mask", "wh", "reg")}
    for _ in range(batch):
        labels = np.array([[j % classes, j, rng.uniform() * (out_w - 1), rng.uniform() * (out_h - 1),
                            2 + rng.uniform() * 20, 4 + rng.uniform() * 30] for j in range(16)], dtype=np.float32)
        hm, ind, mask, wh, reg, _ = detl.build_targets(labels, classes, out_h, out_w, 500, True)
        for k, v in (("hm", hm), ("ind", ind), ("reg_mask", mask.astype(np.float32)), ("wh", wh), ("reg", reg)):
            targets[k].append(torch.from_numpy(v))
    for k, v in targets.items():
        data[f"batch.{k}"] = torch.stack(v)
    s_det = torch.tensor([ts.S_DET0], requires_grad=True)
    s_depth = torch.tensor([ts.S_DEPTH0], requires_grad=True)
    params = list(model.parameters()) + [s_det, s_depth]
    opt = torch.optim.Adam(params, lr=2e-4)

    def step():
        terms = ts.objective(model, s_det, s_depth, data, torch.float32)
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        torch.nn.utils.clip_grad_norm_(params, float("inf"))
        opt.step()

    return step


def cmd_model(args):
    """Same protocol as `depthmot-bench model`: seeded weights, random input, median of runs after 2 warm-ups."""
    ensure_tunables()
    import resource

    import torch

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import torch_models

    torch.set_num_threads(args.threads)
    w, h = (int(v) for v in args.input_size.split("x"))
    model = torch_models.build_fairmot() if args.arch == "fairmot-dla34" else torch_models.build_depthmot()
    torch_models.fill_seeded(model, 1)
    if args.dcn == "conv3x3":
        replace_dcn_by_conv(torch, torch_models, model)
    if args.train_step and args.arch != "depthmot-dla34":
        sys.exit("bench_torch.py: --train-step needs --arch depthmot-dla34")
    model.train(args.backward or args.train_step)
    gen = torch.Generator().manual_seed(7)
    x = torch.rand(args.batch, 3, h, w, generator=gen)

    def run():
        if args.arch == "fairmot-dla34":
            return list(model(x).values())
        out = model.detect_and_depth(x)
        axisangle, translation, _ = model.pose(x, x, invert=False)
        return list(out.values()) + [axisangle, translation]

    step = make_train_step(torch, model, args.batch, w, h, gen) if args.train_step else None
    cotangents = None
    if args.backward:
        with torch.no_grad():
            cotangents = [torch.randn(o.shape, generator=gen) for o in run()]
    times = []
    for r in range(args.runs + 2):
        for p in model.parameters():
            p.grad = None
        t0 = time.perf_counter()
        if step:
            step()
        elif args.backward:
            loss = sum((o * g).sum() for o, g in zip(run(), cotangents))
            loss.backward()
        else:
            with torch.no_grad():
                run()
        ms = (time.perf_counter() - t0) * 1e3
        print(f"run {r + 1}/{args.runs + 2}: {ms:.1f} ms{' (warm-up)' if r < 2 else ''}", file=sys.stderr, flush=True)
        if r >= 2:
            times.append(ms)
    med = statistics.median(times)
    macs = MODEL_GMAC[args.arch] * 1e9 * args.batch * (w * h) / (1088 * 608)
    gflops = (3.0 if args.backward else 1.0) * 2 * macs / (med * 1e6)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kind = "training step" if args.train_step else "forward+backward" if args.backward else "forward"
    flops_text = "" if args.train_step else f", {gflops:.1f} GFLOP/s"
    print(f"pytorch {torch.__version__} {args.arch} (DCN: {args.dcn}) {args.input_size} batch {args.batch}, "
          f"{args.threads} thread(s), {kind}: {med:.1f} ms (median of {args.runs}){flops_text}, "
          f"peak RSS {peak_mb:.0f} MB")
    if args.json:
        write_atomically(args.json, json.dumps({
            "framework": f"pytorch {torch.__version__}", "arch": args.arch, "dcn": args.dcn,
            "input_size": args.input_size,
            "batch": args.batch, "threads": args.threads, "backward": args.backward, "train_step": args.train_step,
            "ms": round(med, 3), "gflops": None if args.train_step else round(gflops, 2),
            "peak_rss_mb": round(peak_mb, 1)}) + "\n")


def positive(min_value):
    def parse(text):
        v = int(text)
        if v < min_value:
            raise argparse.ArgumentTypeError(f"must be at least {min_value}")
        return v

    return parse


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("layers", help="time the DepthMOT layer rows under PyTorch")
    p.add_argument("--threads", type=positive(1), default=2, help="torch.set_num_threads (default 2)")
    p.add_argument("--json", help="also write the results to this file (atomically)")
    p.add_argument("--runs", type=positive(MIN_RUNS), default=MIN_RUNS, help=f"timed runs, >= {MIN_RUNS}")
    p.add_argument("--filter", default="", help="only the rows whose name contains this")
    p.set_defaults(fn=cmd_layers)
    c = sub.add_parser("compare", help="side-by-side Markdown table of two result files")
    c.add_argument("ours", help="JSON of A (e.g. depthmot-bench layers --json)")
    c.add_argument("theirs", help="JSON of B (e.g. bench_torch.py layers --json)")
    c.set_defaults(fn=cmd_compare)
    m = sub.add_parser("best", help="per-row minimum of several result files of one framework and thread count")
    m.add_argument("files", nargs="+", help="JSON files written by `layers --json`")
    m.add_argument("--json", help="write the merged rows to this file (atomically)")
    m.set_defaults(fn=cmd_best)
    d = sub.add_parser("model", help="time a whole network (as depthmot-bench model)")
    d.add_argument("--arch", choices=sorted(MODEL_GMAC), default="fairmot-dla34")
    d.add_argument("--input-size", default="1088x608", help="WxH, multiples of 32")
    d.add_argument("--batch", type=positive(1), default=1)
    d.add_argument("--backward", action="store_true", help="forward in training mode + backward")
    d.add_argument("--train-step", action="store_true",
                   help="a whole DepthMOT training step (objective, backward, gradient norm, Adam); depthmot-dla34")
    d.add_argument("--threads", type=positive(1), default=2, help="torch.set_num_threads (default 2)")
    d.add_argument("--runs", type=positive(1), default=7)
    d.add_argument("--dcn", choices=["torchvision", "conv3x3"], default="torchvision",
                   help="torchvision's deform_conv2d (what a PyTorch user gets), or every DCN replaced by a plain "
                        "3x3 convolution (the compute-bound anchor)")
    d.add_argument("--json", help="also write the result to this file (atomically)")
    d.set_defaults(fn=cmd_model)
    args = parser.parse_args()
    args.fn(args)


if __name__ == "__main__":
    main()
