// `depthmot-bench loader`: does the prefetching DataLoader (train/loader.h) keep a training step fed?
//
// Without --data it first writes a look-alike VisDrone2019-MOT folder (two sequences of 1904x1071 JPEGs:
// a drifting, blurred-noise background with 40 textured boxes per frame and their annotation files) to a
// temp dir, removed at the end. It then times (1) building a batch on one thread with nothing else running
// (decode three frames per sample, augment, resize, targets, collate), and (2) the pipeline: workers build
// ahead while the consumer simulates a network step by sleeping (or spinning, --spin) --consume-ms per batch;
// the wait of next() per batch shows whether the network would ever wait on data. Batch 0 is reported apart
// (nothing can be prefetched before the first step).

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "apps/bench/bench.h"
#include "train/datasets.h"
#include "train/loader.h"
#include "train/samples.h"

namespace depthmot::bench {

using core::median;
using core::now_ms;
using core::io::write_file_atomic;

namespace {

namespace fs = std::filesystem;

// Writes `frames` frames of two sequences in the VisDrone layout under root.
void write_lookalike(const fs::path& root, int frames) {
  const int w = 1904, h = 1071, objects = 40;
  const int classes[] = {1, 4, 4, 4, 5, 6, 9};
  for (int s = 0; s < 2; ++s) {
    const std::string name = "uav000000" + std::to_string(s) + "_00000_v";
    fs::create_directories(root / "sequences" / name);
    fs::create_directories(root / "annotations");
    std::mt19937 rng(uint32_t(100 + s));
    // A background larger than the frame, cropped at a drifting offset (camera motion).
    cv::Mat noise(h + 200, w + 200, CV_8UC3), background;
    cv::randu(noise, cv::Scalar(0, 0, 0), cv::Scalar(255, 255, 255));
    cv::GaussianBlur(noise, background, cv::Size(0, 0), 6);
    cv::Mat fine(h, w, CV_8UC3);
    std::vector<std::array<double, 6>> objs;  // x, y, w, h, vx, vy
    for (int k = 0; k < objects; ++k)
      objs.push_back({double(rng() % (w - 100)), double(rng() % (h - 100)), double(20 + rng() % 80),
                      double(20 + rng() % 60), double(int(rng() % 7) - 3), double(int(rng() % 5) - 2)});
    std::vector<std::string> rows(static_cast<size_t>(objects));
    for (int f = 1; f <= frames; ++f) {
      cv::Mat img = background(cv::Rect(f % 200, (f * 2) % 200, w, h)).clone();
      cv::randn(fine, cv::Scalar(0, 0, 0), cv::Scalar(8, 8, 8));
      img += fine;
      for (int k = 0; k < objects; ++k) {
        auto& o = objs[size_t(k)];
        o[0] = std::clamp(o[0] + o[4], 0.0, w - o[2] - 1);
        o[1] = std::clamp(o[1] + o[5], 0.0, h - o[3] - 1);
        const cv::Rect r{int(o[0]), int(o[1]), int(o[2]), int(o[3])};
        cv::rectangle(img, r, cv::Scalar(40 + 20 * (k % 9), 200 - 15 * (k % 11), 90 + 13 * (k % 7)),
                      cv::FILLED);
        cv::rectangle(img, r, cv::Scalar(20, 20, 20), 2);
        rows[size_t(k)] += std::to_string(f) + "," + std::to_string(k + 1) + "," + std::to_string(r.x) + "," +
                           std::to_string(r.y) + "," + std::to_string(r.width) + "," +
                           std::to_string(r.height) + ",1," + std::to_string(classes[k % 7]) + ",0,0\n";
      }
      char file[32];
      std::snprintf(file, sizeof file, "%07d.jpg", f);
      if (!cv::imwrite((root / "sequences" / name / file).string(), img, {cv::IMWRITE_JPEG_QUALITY, 90}))
        throw std::runtime_error("cannot write " + (root / "sequences" / name / file).string());
    }
    std::string text;  // sorted by id then frame, as VisDrone
    for (const auto& r : rows) text += r;
    write_file_atomic((root / "annotations" / (name + ".txt")).string(), text);
  }
}

void consume(double ms, bool spin) {
  if (!spin) {
    std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(ms));
    return;
  }
  const double end = now_ms() + ms;
  volatile double sink = 0;
  while (now_ms() < end)
    for (int i = 0; i < 1000; ++i) sink = sink + 1e-9;
}

double max_of(const std::vector<double>& v) {
  return v.empty() ? 0 : *std::max_element(v.begin(), v.end());
}

}  // namespace

CommandHelp loader_help() {
  return {
      "[--data DIR --layout visdrone|uavdt|mot] [options]",
      "Times the training batch loader: the time to build one batch of (t-1, t, t+1) triplets on one "
      "thread, then the wait of the consumer per batch while --workers threads prefetch and a simulated "
      "network step sleeps (or spins, --spin) --consume-ms. Without --data a look-alike VisDrone folder of "
      "1904x1071 JPEGs is written to a temp dir first. --augment turns on HSV jitter and horizontal flip; "
      "--letterbox uses FairMOT's letterbox instead of DepthMOT's plain resize."};
}

void declare_loader_options(cli::Parser& p, LoaderOptions& o) {
  p.option("--data", o.data, "DIR", "the dataset folder, in --layout")
      .must_exist(cli::PathKind::kDirectory)
      .default_text("a look-alike VisDrone folder in a temp dir");
  p.choice("--layout", o.layout, {"visdrone", "uavdt", "mot"}, "the layout of --data");
  p.option("--batch", o.batch, "B", "triplets per batch").range(1, 64);
  p.size("--size", o.width, o.height, "WxH", "network input").range(32, 8192).multiple_of(32);
  p.option("--workers", o.workers, "N", "threads building batches ahead; 0: next() builds them").range(0, 64);
  p.option("--prefetch", o.prefetch, "N", "batches built or being built ahead of the consumer").range(1, 64);
  p.option("--batches", o.batches, "N", "batches the consumer takes from the pipeline").range(1, 10000);
  p.option("--consume-ms", o.consume_ms, "MS", "the simulated network step per batch, in ms").range(0, 60000);
  p.flag("--spin", o.spin, "the simulated step spins instead of sleeping");
  p.flag("--augment", o.augment, "HSV jitter and horizontal flip");
  p.flag("--letterbox", o.letterbox, "FairMOT's letterbox instead of DepthMOT's plain resize");
}

int run_loader(const LoaderOptions& o) {
  if (o.data.empty() && o.layout != "visdrone")
    throw cli::UsageError("--layout " + o.layout + " needs --data DIR (the look-alike folder is VisDrone)");
  fs::path temp;
  std::string root = o.data;
  if (root.empty()) {
    temp = fs::temp_directory_path() / ("depthmot_bench_loader_" + std::to_string(::getpid()));
    fs::remove_all(temp);
    const int frames = (o.batches * o.batch + 1) / 2 + 2;  // one epoch covers every batch
    const double t0 = now_ms();
    write_lookalike(temp, frames);
    std::printf(
        "wrote a look-alike VisDrone folder: 2 sequences x %d frames of 1904x1071 JPEG (%.1f s) in %s\n",
        frames, (now_ms() - t0) / 1e3, temp.string().c_str());
    root = temp.string();
  }
  struct Cleanup {
    fs::path p;
    ~Cleanup() {
      std::error_code ec;
      if (!p.empty()) fs::remove_all(p, ec);
    }
  } cleanup{temp};

  const train::DatasetIndex index = train::load_dataset(o.layout, root);
  train::SampleOptions so;
  so.width = o.width, so.height = o.height;
  so.resize = o.letterbox ? train::ResizeMode::Letterbox : train::ResizeMode::Plain;
  so.hsv = so.flip = o.augment;
  if (o.layout == "visdrone") {
    so.class_map = train::depthmot_visdrone_class_map();
    so.num_classes = 2;
  } else {
    std::vector<int> all;
    for (int c = -1; c <= 12; ++c) all.push_back(c);
    so.class_map = train::single_class_map(all);
  }
  train::LoaderOptions lo;
  lo.batch_size = o.batch;
  lo.prefetch = o.prefetch;
  lo.drop_last = true;

  // (1) One thread, nothing else running.
  lo.workers = 0;
  std::vector<double> build, decode;
  {
    train::DataLoader loader(index, so, lo);
    std::printf("%s: %zu sequences, %lld frames, %zu triplets, %lld batches of %d per epoch at %dx%d%s%s\n",
                o.layout.c_str(), index.sequences.size(), (long long)index.num_frames(), loader.refs().size(),
                (long long)loader.batches_per_epoch(), o.batch, o.width, o.height,
                o.augment ? ", HSV + flip" : "", o.letterbox ? ", letterbox" : ", plain resize");
    if (loader.batches_per_epoch() < 1)
      throw std::runtime_error("the dataset has fewer triplets than a batch");
    loader.start_epoch(0);
    train::Batch b;
    for (int i = 0; i < 5 && loader.next(&b); ++i)
      if (i > 0) build.push_back(b.build_ms);  // batch 0 is a warm-up
    // The decode share: cv::imread of the frames of one batch.
    for (int r = 0; r < 4; ++r) {
      const double t0 = now_ms();
      for (int64_t s : loader.batch_samples(0, 0)) {
        const train::SampleRef& ref = loader.refs()[size_t(s)];
        for (int f : ref.frames)
          if (cv::imread(index.sequences[size_t(ref.seq)].frames[size_t(f)].image).empty())
            throw std::runtime_error("cannot decode a frame");
      }
      decode.push_back(now_ms() - t0);
    }
  }
  std::printf(
      "\n(1) one batch built by next() itself, no workers (decode 3 x %d frames, augment, resize, targets,\n"
      "    collate; OpenCV may use its TBB pool inside): median %.1f ms (%.1f ms per triplet), of which\n"
      "    cv::imread of the %d frames: median %.1f ms\n",
      o.batch, median(build), median(build) / o.batch, 3 * o.batch, median(decode));

  // (2) The pipeline.
  lo.workers = o.workers;
  train::DataLoader loader(index, so, lo);
  std::vector<double> waits, builds;
  double first_wait = 0;
  int64_t epoch = 0;
  loader.start_epoch(epoch);
  const double t0 = now_ms();
  train::Batch b;
  std::vector<bool> ready;
  std::vector<double> calls;  // the whole next() call, with the release of the previous batch's memory
  for (int i = 0; i < o.batches; ++i) {
    const double c0 = now_ms();
    if (!loader.next(&b)) {
      loader.start_epoch(++epoch);
      if (!loader.next(&b)) break;
    }
    if (i == 0) {
      first_wait = b.wait_ms;
    } else {
      waits.push_back(b.wait_ms);
      calls.push_back(now_ms() - c0);
      ready.push_back(b.prefetched);
    }
    builds.push_back(b.build_ms);
    consume(o.consume_ms, o.spin);
  }
  const double total = now_ms() - t0;
  int waited = 0;
  for (double w : waits) waited += w > 1.0 ? 1 : 0;
  const int not_ready = int(std::count(ready.begin(), ready.end(), false));
  std::printf("\n(2) %d workers, prefetch %d, consumer %s %.0f ms per batch, %zu batches in %.1f s:\n",
              o.workers, o.prefetch, o.spin ? "spins" : "sleeps", o.consume_ms, builds.size(), total / 1e3);
  std::printf("    batch build time in a worker: median %.1f ms, max %.1f ms\n", median(builds),
              max_of(builds));
  std::printf("    consumer wait, batch 0 (cold start): %.1f ms\n", first_wait);
  std::printf("    consumer wait, batches 1..%zu: median %.2f ms, max %.2f ms, %d of %zu waited > 1 ms\n",
              waits.size(), median(waits), max_of(waits), waited, waits.size());
  std::printf("    batches not yet built when next() was called (the step would wait on data): %d of %zu\n",
              not_ready, ready.size());
  std::printf(
      "    next() call incl. freeing the previous batch, batches 1..%zu: median %.2f ms, max %.2f ms\n",
      calls.size(), median(calls), max_of(calls));
  std::printf("    throughput: %.2f batches/s (%.2f if the step cost nothing: workers / build time)\n",
              double(builds.size()) / (total / 1e3), o.workers > 0 ? o.workers * 1e3 / median(builds) : 0.0);
  return cli::kExitOk;
}

}  // namespace depthmot::bench
