#pragma once
// DataLoader: batches of training triplets (train/samples.h) decoded and augmented ahead by worker threads.
//
// Order and content are a function of (dataset, options, epoch) only: the epoch's sample order is a
// Fisher-Yates shuffle under a std::mt19937_64 seeded from (seed, epoch) (or index order without shuffle);
// consecutive runs of batch_size samples form the global batches (the last partial one dropped with
// drop_last); every sample's randomness comes from (seed, epoch, sample index). Workers build whole batches
// (decode, augment, collate) for batch numbers taken in order, at most `prefetch` batches ahead of the
// consumer, and next() hands them out in batch order, so the bytes do not depend on the number of workers
// or on timing. Workers run their core ops single-threaded (omp_set_num_threads(1) in each worker).
//
// Sharding (data parallel): rank r of world_size n takes the global batches r, r + n, r + 2n, ...; every
// rank gets floor(B / n) batches (B the number of global batches), so all ranks step together and the last
// B mod n batches of an epoch are left out.
#include <array>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/tensor.h"
#include "train/dataset.h"
#include "train/losses.h"
#include "train/samples.h"

namespace depthmot::train {

struct LoaderOptions {
  int batch_size = 4;
  bool shuffle = true;
  bool drop_last = true;
  uint64_t seed = 0;  // shuffle seed (the sample randomness uses SampleOptions::seed)
  int workers = 2;    // 0: batches are built by next() itself
  int prefetch = 2;   // batches built or being built ahead of the consumer (>= 1); workers beyond it idle
  int rank = 0, world_size = 1;
};

/// One collated batch.
struct Batch {
  /// prev, cur, next frames: contiguous Float32 [B, 3, H, W], RGB in [0, 1].
  std::array<core::Tensor, 3> images;
  core::Tensor K;                             // Float32 [B, 3, 3], input pixels
  DetBatch det;                               // collate_targets of the samples' targets (frame t)
  std::vector<std::vector<InputBox>> boxes;   // per sample, input pixels
  std::vector<std::vector<InputBox>> ignore;  // per sample, ignore regions, input pixels
  std::vector<std::string> sequences;         // per sample
  std::vector<int> frames;                    // per sample, frame number of t
  std::vector<int64_t> sample_indices;        // per sample, index into DataLoader::refs()
  int64_t epoch = 0;
  int64_t index = 0;        // batch number within this rank's epoch
  double build_ms = 0;      // worker time to decode, augment and collate this batch
  double wait_ms = 0;       // how long next() blocked for it (until the batch was ready; without workers: the
                            // build time)
  bool prefetched = false;  // the batch was already built when next() was called (so any wait_ms is lock /
                            // scheduling latency, not decoding)
};

class DataLoader {
 public:
  /// Checks the options (std::invalid_argument "[DataLoader] expected ..., got ...") and builds the sample
  /// list; no work starts before start_epoch().
  DataLoader(DatasetIndex index, SampleOptions sample_options, LoaderOptions options);
  ~DataLoader();  // stops and joins the workers
  DataLoader(const DataLoader&) = delete;
  DataLoader& operator=(const DataLoader&) = delete;

  /// Starts (or restarts) an epoch at batch `first_batch` (a resumed run continues mid-epoch with the batches
  /// an uninterrupted run would have seen next); batches of a previous epoch not yet consumed are discarded.
  void start_epoch(int64_t epoch, int64_t first_batch = 0);
  /// The next batch of the epoch in order; false after the last one. A worker's error (e.g. an unreadable
  /// image, named in the message) is re-thrown here as std::runtime_error "[DataLoader] batch N: ...";
  /// the following call continues with batch N + 1.
  bool next(Batch* out);

  /// Batches this rank receives per epoch.
  int64_t batches_per_epoch() const;
  /// The sample indices (into refs()) of this rank's batch b of `epoch`.
  std::vector<int64_t> batch_samples(int64_t epoch, int64_t b) const;
  const std::vector<SampleRef>& refs() const { return refs_; }
  const DatasetIndex& index() const { return index_; }

 private:
  struct Slot {
    Batch batch;
    std::exception_ptr error;
  };
  void worker_loop();
  Batch build(int64_t epoch, int64_t b, std::vector<int64_t> samples) const;
  std::vector<int64_t> samples_of(const std::vector<int64_t>& order, int64_t b) const;
  std::vector<int64_t> epoch_order(int64_t epoch) const;

  DatasetIndex index_;
  SampleOptions sample_options_;
  LoaderOptions options_;
  std::vector<SampleRef> refs_;

  std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;
  bool started_ = false;
  uint64_t generation_ = 0;
  int64_t epoch_ = 0;
  std::vector<int64_t> order_;  // this epoch's sample order (global)
  int64_t next_build_ = 0, next_consume_ = 0;
  std::map<int64_t, Slot> ready_;
  std::vector<std::thread> threads_;
};

}  // namespace depthmot::train
