#include "train/loader.h"

#include <omp.h>

#include <chrono>
#include <cstring>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>

#include "train/targets.h"

namespace depthmot::train {

namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

[[noreturn]] void bad_option(const std::string& what, int64_t got) {
  throw std::invalid_argument("[DataLoader] expected " + what + ", got " + std::to_string(got));
}

}  // namespace

DataLoader::DataLoader(DatasetIndex index, SampleOptions sample_options, LoaderOptions options)
    : index_(std::move(index)), sample_options_(std::move(sample_options)), options_(options) {
  if (options_.batch_size < 1) bad_option("batch_size >= 1", options_.batch_size);
  if (options_.workers < 0) bad_option("workers >= 0", options_.workers);
  if (options_.prefetch < 1) bad_option("prefetch >= 1", options_.prefetch);
  if (options_.world_size < 1) bad_option("world_size >= 1", options_.world_size);
  if (options_.rank < 0 || options_.rank >= options_.world_size)
    bad_option("rank in [0, " + std::to_string(options_.world_size) + ")", options_.rank);
  check_sample_options(sample_options_);
  refs_ = make_sample_refs(index_, sample_options_);
  for (int i = 0; i < options_.workers; ++i) threads_.emplace_back([this] { worker_loop(); });
}

DataLoader::~DataLoader() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  for (std::thread& t : threads_) t.join();
}

int64_t DataLoader::batches_per_epoch() const {
  const int64_t n = int64_t(refs_.size()), bs = options_.batch_size;
  const int64_t global = options_.drop_last ? n / bs : (n + bs - 1) / bs;
  return global / options_.world_size;
}

std::vector<int64_t> DataLoader::epoch_order(int64_t epoch) const {
  std::vector<int64_t> order(refs_.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = int64_t(i);
  if (options_.shuffle) {
    // Own Fisher-Yates: std::shuffle / uniform_int_distribution differ between standard libraries.
    std::mt19937_64 rng(sample_seed(options_.seed, epoch, -1));
    for (size_t i = order.size(); i > 1; --i) {
      const uint64_t j = uint64_t((static_cast<unsigned __int128>(rng()) * i) >> 64);
      std::swap(order[i - 1], order[j]);
    }
  }
  return order;
}

std::vector<int64_t> DataLoader::batch_samples(int64_t epoch, int64_t b) const {
  if (b < 0 || b >= batches_per_epoch())
    throw std::invalid_argument("[DataLoader::batch_samples] expected a batch in [0, " +
                                std::to_string(batches_per_epoch()) + "), got " + std::to_string(b));
  return samples_of(epoch_order(epoch), b);
}

std::vector<int64_t> DataLoader::samples_of(const std::vector<int64_t>& order, int64_t b) const {
  const int64_t g = b * options_.world_size + options_.rank;
  const int64_t begin = g * options_.batch_size;
  const int64_t end = std::min<int64_t>(begin + options_.batch_size, int64_t(order.size()));
  return {order.begin() + begin, order.begin() + end};
}

Batch DataLoader::build(int64_t epoch, int64_t b, std::vector<int64_t> samples) const {
  const auto t0 = std::chrono::steady_clock::now();
  Batch batch;
  batch.epoch = epoch;
  batch.index = b;
  batch.sample_indices = std::move(samples);
  const int64_t n = int64_t(batch.sample_indices.size());
  const int64_t h = sample_options_.height, w = sample_options_.width;
  for (auto& img : batch.images) img = core::empty({n, 3, h, w}, core::DType::Float32);
  batch.K = core::empty({n, 3, 3}, core::DType::Float32);
  std::vector<DetTargets> targets;
  for (int64_t i = 0; i < n; ++i) {
    const int64_t s = batch.sample_indices[size_t(i)];
    TrainingSample sample = load_sample(index_, refs_[size_t(s)], sample_options_, epoch, s);
    for (size_t k = 0; k < 3; ++k)
      std::memcpy(batch.images[k].data<float>() + i * 3 * h * w, sample.images[k].data<float>(),
                  size_t(3 * h * w) * sizeof(float));
    std::memcpy(batch.K.data<float>() + i * 9, sample.K.data<float>(), 9 * sizeof(float));
    batch.boxes.push_back(std::move(sample.boxes));
    batch.ignore.push_back(std::move(sample.ignore));
    batch.sequences.push_back(sample.sequence);
    batch.frames.push_back(sample.frame_numbers[1]);
    targets.push_back(std::move(sample.targets));
  }
  batch.det = collate_targets(targets);
  batch.build_ms = ms_since(t0);
  return batch;
}

void DataLoader::start_epoch(int64_t epoch, int64_t first_batch) {
  if (first_batch < 0 || first_batch > batches_per_epoch())
    throw std::invalid_argument("[DataLoader::start_epoch] expected a first batch in [0, " +
                                std::to_string(batches_per_epoch()) + "], got " +
                                std::to_string(first_batch));
  std::vector<int64_t> order = epoch_order(epoch);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++generation_;
    epoch_ = epoch;
    order_ = std::move(order);
    next_build_ = next_consume_ = first_batch;
    ready_.clear();
    started_ = true;
  }
  cv_.notify_all();
}

void DataLoader::worker_loop() {
  // The core ops inside a batch (collate) stay on this thread: the cores belong to the training step.
  omp_set_num_threads(1);
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    cv_.wait(lock, [this] {
      return stop_ || (started_ && next_build_ < batches_per_epoch() &&
                       next_build_ < next_consume_ + options_.prefetch);
    });
    if (stop_) return;
    const int64_t b = next_build_++;
    const uint64_t generation = generation_;
    const int64_t epoch = epoch_;
    std::vector<int64_t> samples = samples_of(order_, b);
    lock.unlock();
    Slot slot;
    try {
      slot.batch = build(epoch, b, std::move(samples));
    } catch (...) {
      slot.error = std::current_exception();
    }
    lock.lock();
    if (generation == generation_) {
      ready_[b] = std::move(slot);
      cv_.notify_all();
    } else {
      lock.unlock();  // a batch of a restarted epoch: freed outside the lock
      slot = Slot();
      lock.lock();
    }
  }
}

bool DataLoader::next(Batch* out) {
  if (!out) throw std::invalid_argument("[DataLoader::next] expected a Batch pointer, got null");
  const auto t0 = std::chrono::steady_clock::now();
  std::unique_lock<std::mutex> lock(mutex_);
  if (!started_) throw std::invalid_argument("[DataLoader::next] expected start_epoch() first, got none");
  if (next_consume_ >= batches_per_epoch()) return false;
  const int64_t b = next_consume_;
  Slot slot;
  bool prefetched = false;
  if (threads_.empty()) {
    const int64_t epoch = epoch_;
    std::vector<int64_t> samples = samples_of(order_, b);
    lock.unlock();
    try {
      slot.batch = build(epoch, b, std::move(samples));
    } catch (...) {
      slot.error = std::current_exception();
    }
    lock.lock();
  } else {
    prefetched = ready_.count(b) > 0;
    cv_.wait(lock, [&] { return ready_.count(b) > 0; });
    slot = std::move(ready_[b]);
    ready_.erase(b);
  }
  ++next_consume_;
  const double wait_ms = ms_since(t0);
  lock.unlock();
  cv_.notify_all();
  if (slot.error) {
    try {
      std::rethrow_exception(slot.error);
    } catch (const std::exception& e) {
      throw std::runtime_error("[DataLoader] batch " + std::to_string(b) + ": " + e.what());
    }
  }
  *out = std::move(slot.batch);
  out->wait_ms = wait_ms;
  out->prefetched = prefetched;
  return true;
}

}  // namespace depthmot::train
