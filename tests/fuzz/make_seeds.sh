#!/usr/bin/env bash
# Regenerates tests/fuzz/seeds/<target>/ (committed; run it only to change the seeds): small valid inputs of
# every reader, from tests/fixtures where they exist, written here otherwise. Needs python3, g++ and
# OpenCV's development files (libopencv-dev) for the image seeds.
set -euo pipefail
cd "$(dirname "$0")"
fix=../fixtures
rm -rf seeds
mkdir -p seeds
python3 - "$fix" <<'PY'
import os, struct, sys, zipfile, zlib
fix = sys.argv[1]
def put(target, name, data):
    os.makedirs(f"seeds/{target}", exist_ok=True)
    with open(f"seeds/{target}/{name}", "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())
def fixture(name, limit=None):
    with open(os.path.join(fix, name), "rb") as f:
        data = f.read()
    return data if limit is None else data[:limit]

# Checkpoints: torch.save zip (stored, zip64, deflate), legacy pickle, and safetensors.
for name in ["ckpt_seq_zip.pth", "ckpt_seq_zip64.pth", "ckpt_seq_legacy.pth", "ckpt_misc_legacy.pth",
             "ckpt_evil_zip.pth", "ckpt_seq_deflate.pth"]:
    put("pth", name, fixture(name))
put("pth", "sample.safetensors", fixture("safetensors_sample.safetensors"))
for name in ["ckpt_seq_zip.pth", "ckpt_seq_zip64.pth", "ckpt_seq_deflate.pth", "ckpt_misc_zip.pth"]:
    put("zip", name, fixture(name))
put("safetensors", "sample.safetensors", fixture("safetensors_sample.safetensors"))
def safetensors(header, data):
    h = header.encode()
    h += b" " * (-len(h) % 8)
    return struct.pack("<Q", len(h)) + h + data
put("safetensors", "f16_bool.safetensors", safetensors(
    '{"a":{"dtype":"F16","shape":[2],"data_offsets":[0,4]},"b":{"dtype":"BOOL","shape":[2,1],'
    '"data_offsets":[4,6]},"__metadata__":{"k":"v"}}', b"\x00\x3c\x00\xc0\x01\x00"))
put("safetensors", "empty.safetensors", safetensors("{}", b""))
# Pickles: data.pkl of a zip checkpoint and the pickles at the start of a legacy one.
with zipfile.ZipFile(os.path.join(fix, "ckpt_seq_zip.pth")) as z:
    for n in z.namelist():
        if n.endswith("data.pkl"):
            put("pickle", "zip_data.pkl", z.read(n))
with zipfile.ZipFile(os.path.join(fix, "ckpt_misc_zip.pth")) as z:
    for n in z.namelist():
        if n.endswith("data.pkl"):
            put("pickle", "misc_data.pkl", z.read(n))
put("pickle", "legacy.pkl", fixture("ckpt_seq_legacy.pth"))

# JSON: a safetensors header, a data config, escapes.
put("json", "header.json", '{"w":{"dtype":"F32","shape":[2,3],"data_offsets":[0,24]},"__metadata__":{"a":"b"}}')
put("json", "config.json", '{"root": "/data", "train": {"mot17": "./data/mot17.train"}, "test": {}}')
put("json", "values.json", '[null, true, false, -0.5e+3, "a\\u00e9\\ud83d\\ude00\\n", {"": []}]')

# MOTChallenge text: ground truth and results of the eval fixtures.
put("eval_text", "gt.txt", fixture("eval/perfect/gt.txt", 2048))
put("eval_text", "tracker.txt", fixture("eval/perfect/tracker.txt", 2048))
put("eval_text", "visdrone.txt", fixture("eval_protocols/visdrone/annotations/uavA.txt", 2048))
put("eval_text", "spaces.txt", "1 1 10 20 30 40 1 1 1.0\n2 1 11 21 30 40 1 1 0.5\n")
put("seqinfo", "perfect.ini", fixture("eval/perfect/seqinfo.ini"))
put("seqinfo", "full.ini", "\ufeff[Sequence]\r\nname=MOT17-02\r\nimDir=img1\r\nframeRate=30\r\nseqLength=600\r\n"
    "imWidth=1920\r\nimHeight=1080\r\nimExt=.jpg\r\n; comment\r\n[Other]\r\nx=y\r\n")

# Detection files (first byte: bit 0 with_class, bit 1 a 795-frame sequence).
put("detections", "mot.txt", "\x00" + "1,-1,10.5,20,30,40,0.9\n1,-1,100,20,30,40,-0.3\n2,-1,11,21,30,40,0.8\n")
put("detections", "class.txt", "\x03" + "1,-1,10,20,30,40,0.9,0,-1,-1\n# comment\n\n3,-1,5,5,6,6,0.5,1,\n")
put("detections", "spaces.txt", "\x00" + "1 -1 10 20 30 40 0.9\r\n")
# BoT-SORT GMC files.
put("warp", "gmc.txt", "0\t1\t0\t0\t0\t1\t0\n1\t1.0001\t-0.0002\t1.5\t0.0002\t1.0001\t-0.75\n")
put("warp", "spaces.txt", "0 1 0 0 0 1 0\r\n\r\n1 0.99 0.01 -3e-1 -0.01 0.99 2\n")

# Training datasets (first byte: low 3 bits the file, bit 3 skip_bad; see fuzz_datasets.cpp).
put("datasets", "visdrone.txt", "\x00" + "1,1,10,20,30,40,1,1,0,0\n2,1,11,21,30,40,0,0,0,0\n3,2,1,2,3,4,1,11,1,2\n")
put("datasets", "visdrone_eval.txt", "\x01" + "1,1,10,20,30,40,1,4,0,0\n5,3,1,1,2,2,1,2,0,1\n")
put("datasets", "uavdt.txt", "\x02" + "1,1,10,20,30,40,1,0,1\n2,1,10,20,30,40,0,1,3\n")
put("datasets", "uavdt_ignore.txt", "\x03" + "1,-1,0,0,5,5,-1,-1,-1\n")
put("datasets", "mot.txt", "\x04" + "1,1,10,20,30,40,1,1,0.8\n2,2,10,20,30,40,0,7,-1\n")
put("datasets", "seqinfo.ini", "\x05" + "[Sequence]\nname=seq\nimDir=img1\nframeRate=25\nseqLength=5\nimWidth=640\n")
put("datasets", "calib.txt", "\x06" + "500 500 320 240\n")
put("datasets", "poses.txt", "\x07" + "1 1 0 0 0 0 1 0 0 0 0 1 0\n2 1 0 0 0.1 0 1 0 0 0 0 1 0.2\n")
put("datasets", "skip_bad.txt", "\x08" + "1,1,10,20,30,40,1,1,0,0\nx,1\n9,1,1,1,1,1,1,1,1,1\n")
# JDE (first byte: bit 0 clear a data config, set a label file; bit 1 skip_bad).
put("jde", "config.json", "\x00" + '{"root": "data", "train": {"a": "a.train", "b": "/abs/b.train"}, "x": 1}')
put("jde", "labels.txt", "\x01" + "0 1 0.5 0.5 0.25 0.5\n1 -1 0.1 0.2 0.1 0.1\n\n")
put("jde", "labels_skip.txt", "\x03" + "0 1 0.5 0.5 0.25 0.5\n0 x 1 1 1 1\n")
PY
# Images: tiny PNG (gray, colour, alpha, 16-bit), JPEG and BMP files written by OpenCV.
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cat > "$tmp/images.cpp" <<'CPP'
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
int main(int, char** argv) {
  const std::string dir = argv[1];
  cv::Mat bgr(6, 8, CV_8UC3), gray(5, 3, CV_8UC1), bgra(4, 4, CV_8UC4), deep(3, 5, CV_16UC1);
  cv::randu(bgr, 0, 255), cv::randu(gray, 0, 255), cv::randu(bgra, 0, 255), cv::randu(deep, 0, 65535);
  bool ok = cv::imwrite(dir + "/bgr.png", bgr) && cv::imwrite(dir + "/gray.png", gray) &&
            cv::imwrite(dir + "/bgra.png", bgra) && cv::imwrite(dir + "/deep.png", deep) &&
            cv::imwrite(dir + "/bgr.jpg", bgr, {cv::IMWRITE_JPEG_QUALITY, 50}) &&
            cv::imwrite(dir + "/gray.jpg", gray) &&
            cv::imwrite(dir + "/progressive.jpg", bgr, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}) &&
            cv::imwrite(dir + "/bgr.bmp", bgr) && cv::imwrite(dir + "/gray.bmp", gray);
  return ok ? 0 : 1;
}
CPP
g++ -std=c++17 -o "$tmp/images" "$tmp/images.cpp" $(pkg-config --cflags --libs opencv4)
mkdir -p seeds/image
"$tmp/images" seeds/image
du -sh seeds
