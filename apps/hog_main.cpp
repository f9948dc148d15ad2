// depthmot-hog: OpenCV's HOG people detector as a detection file, the classical baseline of
// docs/real-data.md (apps/pipeline/hog.h).
#include <cstdio>

#include "apps/cli/cli.h"
#include "apps/pipeline/hog.h"
#include "core/frame_range.h"

int main(int argc, char** argv) {
  using namespace depthmot;
  pipeline::HogOptions o;
  int threads = 0;
  cli::Parser p("depthmot-hog", "INPUT --out DET.txt [options]",
                "Runs OpenCV's HOG people detector (cv::HOGDescriptor, the default people SVM, "
                "detectMultiScale's default parameters) on every frame of INPUT and writes MOTChallenge "
                "detection rows frame,-1,x,y,w,h,score,0,-1,-1 (score: the SVM margin) for depthmot-track "
                "--detections.");
  p.positional("INPUT", o.input, "a video file, a folder of images or a MOTChallenge sequence folder")
      .must_exist()
      .required();
  p.option("--out", o.out, "FILE", "the detection file").writes().required();
  p.option("--frames", o.frames, "A-B", "detect on frames A..B only (A-: to the end)")
      .validate([](const std::string& t) { core::parse_frame_range(t); })
      .default_text("all");
  p.flag("--tighten", o.tighten,
         "OpenCV's people-detect sample: drop boxes inside another, shrink the rest to 0.8 w x 0.8 h "
         "(x + 0.1 w, y + 0.07 h)");
  p.option("--threads", threads, "N", "OpenCV threads").range(1, 1024).default_text("all cores");
  p.flag("--quiet", o.quiet, "no progress bar or summary");
  p.allow_config();
  return cli::run(argc, argv, p, [&] {
    if (threads > 0) cv::setNumThreads(threads);
    const long long n = pipeline::run_hog(o);
    if (!o.quiet) std::fprintf(stderr, "depthmot-hog: %lld detections -> %s\n", n, o.out.c_str());
    return cli::kExitOk;
  });
}
