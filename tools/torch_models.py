"""PyTorch versions of FairMOT's DLA-34 `DLASeg` and DepthMOT's `DLADepth`, written from the official
architectures (FairMOT src/lib/models/networks/pose_dla_dcn.py; DepthMOT's DLADepth with monodepth2's
networks/depth_decoder.py and pose_decoder.py), plus the seeded weights of nn/seeded.h.

Used by tools/fixtures/models.py (fixtures for tests/test_models.cpp) and tools/bench_torch.py. Needs only
torch and torchvision (Debian's 1.13 / 0.14); the DCN is torchvision.ops.deform_conv2d, so no DCNv2 build.

  build_fairmot()  -> DLASeg(heads hm=1, wh=4, id=128, reg=2), forward(x) -> dict of head outputs
  build_depthmot() -> DLADepth(heads hm=5, wh=4, reg=2), inference(cur, prev) -> dict (see DLADepth)
  fill_seeded(model, seed) fills every state_dict entry exactly as nn::fill_seeded does in C++.
  check_state_dict(model, tsv) asserts names, shapes and order against a reference TSV.

Run directly (/usr/bin/python3 tools/torch_models.py) to check both state_dicts against the TSVs.
"""

import math
import os

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BN_MOMENTUM = 0.1


def _bn(c):
    return nn.BatchNorm2d(c, eps=1e-5, momentum=BN_MOMENTUM)


# ------------------------------------------------------------------------------------------------------------
# DLA-34 backbone (FairMOT pose_dla_dcn.py structure)


class BasicBlock(nn.Module):
    def __init__(self, cin, cout, stride=1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = _bn(cout)
        self.relu = nn.ReLU()
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = _bn(cout)

    def forward(self, x, residual=None):
        if residual is None:
            residual = x
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + residual)


class Root(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, 1, 1, 0, bias=False)
        self.bn = _bn(cout)
        self.relu = nn.ReLU()

    def forward(self, *children):
        return self.relu(self.bn(self.conv(torch.cat(children, 1))))


class Tree(nn.Module):
    def __init__(self, levels, cin, cout, stride=1, level_root=False, root_dim=0):
        super().__init__()
        if root_dim == 0:
            root_dim = 2 * cout
        if level_root:
            root_dim += cin
        self.levels = levels
        self.level_root = level_root
        if levels == 1:
            self.tree1 = BasicBlock(cin, cout, stride)
            self.tree2 = BasicBlock(cout, cout, 1)
            self.root = Root(root_dim, cout)
        else:
            self.tree1 = Tree(levels - 1, cin, cout, stride, root_dim=0)
            self.tree2 = Tree(levels - 1, cout, cout, 1, root_dim=root_dim + cout)
        self.downsample = nn.MaxPool2d(stride, stride=stride) if stride > 1 else None
        self.project = None
        if cin != cout:
            self.project = nn.Sequential(nn.Conv2d(cin, cout, 1, 1, bias=False), _bn(cout))

    def forward(self, x, residual=None, children=None):
        children = [] if children is None else children
        bottom = self.downsample(x) if self.downsample is not None else x
        residual = self.project(bottom) if self.project is not None else bottom
        if self.level_root:
            children.append(bottom)
        if self.levels == 1:
            x1 = self.tree1(x, residual)
            x2 = self.tree2(x1)
            return self.root(x2, x1, *children)
        x1 = self.tree1(x)
        children.append(x1)
        return self.tree2(x1, children=children)


def _conv_bn_relu(cin, cout, k, stride):
    return nn.Sequential(nn.Conv2d(cin, cout, k, stride, k // 2, bias=False), _bn(cout), nn.ReLU())


class DLA(nn.Module):
    """DLA-34: forward returns the six level outputs [16@1, 32@1/2, 64@1/4, 128@1/8, 256@1/16, 512@1/32]."""

    def __init__(self, with_fc):
        super().__init__()
        ch = [16, 32, 64, 128, 256, 512]
        self.base_layer = _conv_bn_relu(3, ch[0], 7, 1)
        self.level0 = _conv_bn_relu(ch[0], ch[0], 3, 1)
        self.level1 = _conv_bn_relu(ch[0], ch[1], 3, 2)
        self.level2 = Tree(1, ch[1], ch[2], 2, level_root=False)
        self.level3 = Tree(2, ch[2], ch[3], 2, level_root=True)
        self.level4 = Tree(2, ch[3], ch[4], 2, level_root=True)
        self.level5 = Tree(1, ch[4], ch[5], 2, level_root=True)
        if with_fc:  # attached by FairMOT's ImageNet loader; unused
            self.fc = nn.Conv2d(ch[5], 1000, 1, 1, 0, bias=True)

    def forward(self, x):
        x = self.base_layer(x)
        out = []
        for i in range(6):
            x = getattr(self, f"level{i}")(x)
            out.append(x)
        return out


# ------------------------------------------------------------------------------------------------------------
# Neck: DCN, DeformConv, IDAUp, DLAUp


class DCN(nn.Module):
    """CharlesShang/DCNv2 `DCN` (3x3, stride 1, pad 1, one deformable group) on torchvision deform_conv2d."""

    def __init__(self, cin, cout):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(cout, cin, 3, 3))
        self.bias = nn.Parameter(torch.empty(cout))
        self.conv_offset_mask = nn.Conv2d(cin, 27, 3, 1, 1, bias=True)
        nn.init.kaiming_uniform_(self.weight, a=math.sqrt(5))
        nn.init.zeros_(self.bias)
        nn.init.zeros_(self.conv_offset_mask.weight)
        nn.init.zeros_(self.conv_offset_mask.bias)

    def forward(self, x):
        o1, o2, m = torch.chunk(self.conv_offset_mask(x), 3, dim=1)
        offset = torch.cat((o1, o2), dim=1)
        mask = torch.sigmoid(m)
        return torchvision.ops.deform_conv2d(x, offset, self.weight, self.bias, stride=1, padding=1,
                                             dilation=1, mask=mask)


class DeformConv(nn.Module):
    """DCN -> BN -> ReLU; `actf` registered before `conv`, as in FairMOT."""

    def __init__(self, cin, cout):
        super().__init__()
        self.actf = nn.Sequential(_bn(cout), nn.ReLU())
        self.conv = DCN(cin, cout)

    def forward(self, x):
        return self.actf(self.conv(x))


class IDAUp(nn.Module):
    def __init__(self, o, channels, up_f):
        super().__init__()
        for i in range(1, len(channels)):
            f = int(up_f[i])
            setattr(self, f"proj_{i}", DeformConv(channels[i], o))
            up = nn.ConvTranspose2d(o, o, 2 * f, stride=f, padding=f // 2, output_padding=0, groups=o,
                                    bias=False)
            setattr(self, f"up_{i}", up)
            setattr(self, f"node_{i}", DeformConv(o, o))

    def forward(self, layers, startp, endp):
        """Updates layers[startp + 1 .. endp) in place."""
        for i in range(startp + 1, endp):
            j = i - startp
            layers[i] = getattr(self, f"up_{j}")(getattr(self, f"proj_{j}")(layers[i]))
            layers[i] = getattr(self, f"node_{j}")(layers[i] + layers[i - 1])


class DLAUp(nn.Module):
    def __init__(self, startp, channels, scales):
        super().__init__()
        self.startp = startp
        in_channels = list(channels)
        scales = list(scales)
        for i in range(len(channels) - 1):
            j = -i - 2
            up_f = [s // scales[j] for s in scales[j:]]
            setattr(self, f"ida_{i}", IDAUp(channels[j], in_channels[j:], up_f))
            n = len(channels) + j + 1  # index j + 1 from the front
            scales[n:] = [scales[j]] * (len(scales) - n)
            in_channels[n:] = [channels[j]] * (len(in_channels) - n)

    def forward(self, layers):
        out = [layers[-1]]
        for i in range(len(layers) - self.startp - 1):
            getattr(self, f"ida_{i}")(layers, len(layers) - i - 2, len(layers))
            out.insert(0, layers[-1])
        return out


def _head(classes, head_conv=256):
    return nn.Sequential(nn.Conv2d(64, head_conv, 3, 1, 1, bias=True), nn.ReLU(),
                         nn.Conv2d(head_conv, classes, 1, 1, 0, bias=True))


class _DLADetector(nn.Module):
    """base + dla_up + ida_up + heads, shared by DLASeg and DLADepth."""

    def _build(self, heads, with_fc):
        self.first_level, self.last_level = 2, 5
        channels = [16, 32, 64, 128, 256, 512]
        self.base = DLA(with_fc)
        self.dla_up = DLAUp(self.first_level, channels[self.first_level:], [1, 2, 4, 8])
        self.ida_up = IDAUp(64, channels[self.first_level:self.last_level], [1, 2, 4])
        self.heads = dict(heads)
        for name, classes in heads:
            head = _head(classes)
            head[-1].bias.data.fill_(-2.19 if name == "hm" else 0.0)
            setattr(self, name, head)

    def _detect(self, levels):
        """levels: the six DLA outputs (not modified). Returns {head: output} at stride 4."""
        x = self.dla_up(list(levels))
        y = [x[i].clone() for i in range(self.last_level - self.first_level)]
        self.ida_up(y, 0, len(y))
        return {name: getattr(self, name)(y[-1]) for name in self.heads}


class DLASeg(_DLADetector):
    """FairMOT DLA-34. forward(x [N,3,H,W] RGB in [0,1], H, W multiples of 32) -> {hm, wh, id, reg} at H/4."""

    def __init__(self, heads=(("hm", 1), ("wh", 4), ("id", 128), ("reg", 2)), with_fc=True):
        super().__init__()
        self._build(heads, with_fc)

    def forward(self, x):
        return self._detect(self.base(x))


# ------------------------------------------------------------------------------------------------------------
# DepthMOT: monodepth2 depth decoder, pose encoder / decoder, geometry


class Conv3x3(nn.Module):
    """ReflectionPad2d(1) then a 3x3 conv with bias and no padding."""

    def __init__(self, cin, cout):
        super().__init__()
        self.pad = nn.ReflectionPad2d(1)
        self.conv = nn.Conv2d(cin, cout, 3)

    def forward(self, x):
        return self.conv(self.pad(x))


class ConvBlock(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.conv = Conv3x3(cin, cout)
        self.nonlin = nn.ELU(alpha=1.0)

    def forward(self, x):
        return self.nonlin(self.conv(x))


class DepthDecoder(nn.Module):
    """monodepth2 DepthDecoder with named modules; forward(5 features) -> [disp_0, disp_1, disp_2, disp_3]."""

    def __init__(self, enc=(64, 64, 128, 256, 512), dec=(16, 32, 64, 128, 256)):
        super().__init__()
        self.enc, self.dec = list(enc), list(dec)
        for i in range(4, -1, -1):
            cin = self.enc[-1] if i == 4 else self.dec[i + 1]
            setattr(self, f"upconv_{i}_0", ConvBlock(cin, self.dec[i]))
            cin = self.dec[i] + (self.enc[i - 1] if i > 0 else 0)
            setattr(self, f"upconv_{i}_1", ConvBlock(cin, self.dec[i]))
        for s in range(4):
            setattr(self, f"dispconv_{s}", Conv3x3(self.dec[s], 1))

    def forward(self, feats):
        disps = [None] * 4
        x = feats[-1]
        for i in range(4, -1, -1):
            x = getattr(self, f"upconv_{i}_0")(x)
            x = [F.interpolate(x, scale_factor=2, mode="nearest")]
            if i > 0:
                x.append(feats[i - 1])
            x = getattr(self, f"upconv_{i}_1")(torch.cat(x, 1))
            if i < 4:
                disps[i] = torch.sigmoid(getattr(self, f"dispconv_{i}")(x))
        return disps


class ResnetEncoder(nn.Module):
    """monodepth2 ResnetEncoder(18, num_input_images=2): torchvision ResNet-18 with conv1 6->64.
    forward(pair [N,6,H,W] in [0,1]) -> the five feature maps 64@1/2, 64@1/4, 128@1/8, 256@1/16, 512@1/32."""

    def __init__(self, num_input_images=2):
        super().__init__()
        self.encoder = torchvision.models.resnet18(weights=None)
        self.encoder.conv1 = nn.Conv2d(3 * num_input_images, 64, 7, 2, 3, bias=False)

    def forward(self, x):
        e = self.encoder
        x = (x - 0.45) / 0.225
        f = [e.relu(e.bn1(e.conv1(x)))]
        f.append(e.layer1(e.maxpool(f[-1])))
        f.append(e.layer2(f[-1]))
        f.append(e.layer3(f[-1]))
        f.append(e.layer4(f[-1]))
        return f


class PoseDecoder(nn.Module):
    """monodepth2 PoseDecoder(num_input_features=1, frames=2): forward(512@1/32) -> axisangle, translation,
    each [N, 2, 1, 3], scaled by 0.01."""

    def __init__(self, cin=512, frames=2):
        super().__init__()
        self.frames = frames
        self.squeeze = nn.Conv2d(cin, 256, 1)
        self.pose_0 = nn.Conv2d(256, 256, 3, 1, 1)
        self.pose_1 = nn.Conv2d(256, 256, 3, 1, 1)
        self.pose_2 = nn.Conv2d(256, 6 * frames, 1)

    def forward(self, feat):
        out = F.relu(self.squeeze(feat))
        out = F.relu(self.pose_0(out))
        out = F.relu(self.pose_1(out))
        out = self.pose_2(out)
        out = 0.01 * out.mean(3).mean(2).view(-1, self.frames, 1, 6)
        return out[..., :3], out[..., 3:]


def disp_to_depth(disp, min_depth=0.1, max_depth=500.0):
    """Returns (scaled_disp, depth)."""
    lo, hi = 1.0 / max_depth, 1.0 / min_depth
    scaled = lo + (hi - lo) * disp
    return scaled, 1.0 / scaled


def rot_from_axisangle(vec):
    """vec [N, 1, 3] -> [N, 4, 4] rotation (Rodrigues: R = c I + s [k]x + (1 - c) k k^T), angle = |vec|."""
    angle = torch.norm(vec, 2, 2, True)  # [N, 1, 1]
    axis = vec / (angle + 1e-7)
    c, s = torch.cos(angle)[:, 0, 0], torch.sin(angle)[:, 0, 0]
    x, y, z = axis[:, 0, 0], axis[:, 0, 1], axis[:, 0, 2]
    t = 1 - c
    n = vec.shape[0]
    rot = torch.zeros((n, 4, 4), dtype=vec.dtype, device=vec.device)
    rot[:, 0, 0] = x * x * t + c
    rot[:, 0, 1] = x * y * t - z * s
    rot[:, 0, 2] = z * x * t + y * s
    rot[:, 1, 0] = x * y * t + z * s
    rot[:, 1, 1] = y * y * t + c
    rot[:, 1, 2] = y * z * t - x * s
    rot[:, 2, 0] = z * x * t - y * s
    rot[:, 2, 1] = y * z * t + x * s
    rot[:, 2, 2] = z * z * t + c
    rot[:, 3, 3] = 1
    return rot


def transformation_from_parameters(axisangle, translation, invert=False):
    """axisangle, translation [N, 1, 3] -> [N, 4, 4]: T(t) R, or R^T T(-t) when invert."""
    rot = rot_from_axisangle(axisangle)
    t = translation.clone()
    if invert:
        rot = rot.transpose(1, 2)
        t = -t
    tm = torch.eye(4, dtype=t.dtype, device=t.device).repeat(t.shape[0], 1, 1)
    tm[:, :3, 3] = t[:, 0, :]
    return torch.matmul(rot, tm) if invert else torch.matmul(tm, rot)


class DLADepth(_DLADetector):
    """DepthMOT: DLASeg (no base.fc) + depth decoder on level1..level5 (level1 concatenated with itself) +
    pose net on the channel concatenation of two frames."""

    def __init__(self, heads=(("hm", 5), ("wh", 4), ("reg", 2))):
        super().__init__()
        self._build(heads, with_fc=False)
        self.depth_decoder = DepthDecoder()
        self.pose_encoder = ResnetEncoder(2)
        self.pose_decoder = PoseDecoder()

    def detect_and_depth(self, x):
        """-> {heads..., disp_0..disp_3}."""
        levels = self.base(x)
        out = self._detect(levels)
        feats = [torch.cat((levels[1], levels[1]), 1)] + list(levels[2:])
        for s, d in enumerate(self.depth_decoder(feats)):
            out[f"disp_{s}"] = d
        return out

    def pose(self, a, b, invert=False):
        """Pose net on cat[a, b] -> (axisangle [N,2,1,3], translation [N,2,1,3], transform [N,4,4])."""
        axisangle, translation = self.pose_decoder(self.pose_encoder(torch.cat((a, b), 1))[-1])
        transform = transformation_from_parameters(axisangle[:, 0], translation[:, 0], invert)
        return axisangle, translation, transform

    def inference(self, cur, prev):
        """Tracker inference: heads and disparities of `cur`, pose of cat[prev, cur] (invert=False)."""
        out = self.detect_and_depth(cur)
        out["axisangle"], out["translation"], out["transform"] = self.pose(prev, cur, invert=False)
        return out


def build_fairmot(with_fc=True):
    return DLASeg(with_fc=with_fc)


def build_depthmot():
    return DLADepth()


# ------------------------------------------------------------------------------------------------------------
# Seeded weights (nn/seeded.h) and state_dict checks

_M64 = (1 << 64) - 1


def splitmix64(x):
    """Vectorised splitmix64 on a numpy uint64 array (wraparound arithmetic)."""
    with np.errstate(over="ignore"):
        z = x + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def seeded_uniform(seed, k, n):
    """u_i = (splitmix64((seed * 1000003 + k) * 2^32 + i) >> 40) * 2^-24 for i < n, float64 in [0, 1)."""
    base = (((seed * 1000003 + k) & _M64) << 32) & _M64
    with np.errstate(over="ignore"):
        x = np.uint64(base) + np.arange(n, dtype=np.uint64)
    return (splitmix64(x) >> np.uint64(40)).astype(np.float64) * 2.0**-24


def seeded_values(seed, k, name, shape, bn_modules):
    """The value of state_dict entry k (float64 numpy array of `shape`) under nn::fill_seeded's rules."""
    n = int(np.prod(shape)) if len(shape) else 1
    leaf = name.rsplit(".", 1)[-1]
    parent = name[: len(name) - len(leaf)]
    if leaf == "num_batches_tracked":
        return np.zeros(shape)
    u = seeded_uniform(seed, k, n)
    if leaf == "running_var":
        v = 0.5 + u
    elif leaf == "running_mean":
        v = 0.2 * (u - 0.5)
    elif leaf == "weight" and len(shape) == 1 and parent in bn_modules:
        v = 0.5 + u
    elif leaf == "bias":
        v = 0.2 * (u - 0.5)
    else:
        fan_in = n / shape[0] if len(shape) >= 1 and shape[0] > 0 else 1.0
        v = (2.0 * u - 1.0) * np.sqrt(6.0 / fan_in)
    return v.reshape(shape)


@torch.no_grad()
def fill_seeded(model, seed):
    """Overwrites every parameter and buffer like nn::fill_seeded(model, seed)."""
    sd = model.state_dict()
    bn_modules = {name[: -len("running_mean")] for name in sd if name.endswith("running_mean")}
    for k, (name, t) in enumerate(sd.items()):
        v = seeded_values(seed, k, name, tuple(t.shape), bn_modules)
        t.copy_(torch.from_numpy(v))  # double -> dtype, round to nearest


def seeded_tensor(seed, k, shape, lo=0.0, hi=1.0, dtype=torch.float32):
    """lo + (hi - lo) u over `shape` (row-major): inputs and cotangents C++ regenerates bit for bit."""
    u = seeded_uniform(seed, k, int(np.prod(shape)))
    return torch.from_numpy(lo + (hi - lo) * u).reshape(shape).to(dtype)


def read_tsv(path):
    """[(name, shape tuple)] from a state_dict TSV (columns name, shape as AxB, dtype, kind, numel)."""
    rows = []
    with open(path) as f:
        next(f)
        for line in f:
            if not line.strip():
                continue
            name, shape = line.rstrip("\n").split("\t")[:2]
            dims = () if shape in ("", "scalar") else tuple(int(s) for s in shape.split("x"))
            rows.append((name, dims))
    return rows


def check_state_dict(model, tsv, drop_prefixes=()):
    """Asserts that model.state_dict() has exactly the TSV's names, shapes and order (minus drop_prefixes)."""
    want = [r for r in read_tsv(tsv) if not r[0].startswith(tuple(drop_prefixes))]
    have = [(n, tuple(t.shape)) for n, t in model.state_dict().items()]
    if have != want:
        for i, (a, b) in enumerate(zip(have, want)):
            if a != b:
                raise AssertionError(f"{tsv}: entry {i}: model {a} vs reference {b}")
        raise AssertionError(f"{tsv}: model has {len(have)} entries, reference {len(want)}")


def reference_tsv(name):
    for root in (os.path.join(REPO_ROOT, "..", "shared", "reference"), "/work/shared/reference"):
        path = os.path.join(root, name)
        if os.path.exists(path):
            return path
    raise FileNotFoundError(f"{name} not found in shared/reference")


def check_all():
    check_state_dict(build_fairmot(), reference_tsv("fairmot_dla34_state_dict.tsv"))
    check_state_dict(build_fairmot(with_fc=False), reference_tsv("fairmot_dla34_state_dict.tsv"),
                     ("base.fc.",))
    check_state_dict(build_depthmot(), reference_tsv("depthmot_dla_depth_state_dict.tsv"))


if __name__ == "__main__":
    check_all()
    print("state_dicts match the reference TSVs")
