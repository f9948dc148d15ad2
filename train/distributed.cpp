#include "train/distributed.h"

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <stdexcept>
#include <thread>

#include "core/autograd/grad_mode.h"
#include "core/core.h"
#include "core/progress.h"
#include "nn/layers.h"

#ifdef DEPTHMOT_HAVE_MPI
#include <malloc.h>
#include <mpi.h>
#endif

namespace depthmot::train {

namespace {

int env_int(const char* name) {
  const char* v = std::getenv(name);
  return v && *v ? std::atoi(v) : -1;
}

}  // namespace

bool mpi_available() {
#ifdef DEPTHMOT_HAVE_MPI
  return true;
#else
  return false;
#endif
}

int launcher_world_size() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "SLURM_NTASKS"}) {
    // srun sets SLURM_NTASKS for every job step, MPI or not: it counts only beside a PMI rank.
    if (std::strcmp(name, "SLURM_NTASKS") == 0 && env_int("PMIX_RANK") < 0 && env_int("PMI_RANK") < 0) break;
    const int n = env_int(name);
    if (n > 0) return n;
  }
  return 1;
}

#ifdef DEPTHMOT_HAVE_MPI
struct ProcessGroup::Impl {
  MPI_Comm comm = MPI_COMM_NULL;
  std::map<int, MPI_Request> pending;  // nonblocking sums by handle, until done
  int next_handle = 0;
  ~Impl() {
    if (comm != MPI_COMM_NULL && comm != MPI_COMM_WORLD) {
      int finalized = 0;
      MPI_Finalized(&finalized);
      if (!finalized) MPI_Comm_free(&comm);
    }
  }
};
#else
struct ProcessGroup::Impl {};
#endif

ProcessGroup::ProcessGroup() = default;
ProcessGroup::~ProcessGroup() = default;
ProcessGroup::ProcessGroup(ProcessGroup&&) noexcept = default;
ProcessGroup& ProcessGroup::operator=(ProcessGroup&&) noexcept = default;

ProcessGroup ProcessGroup::duplicate() const {
  ProcessGroup g;
  g.rank_ = rank_, g.size_ = size_, g.timeout_s_ = timeout_s_, g.interrupt_ = interrupt_;
#ifdef DEPTHMOT_HAVE_MPI
  if (impl_) {
    g.impl_ = std::make_unique<Impl>();
    MPI_Comm_dup(impl_->comm, &g.impl_->comm);
  }
#endif
  return g;
}

void ProcessGroup::abort(const std::string& message) const {
  std::fprintf(stderr, "\ndepthmot: rank %d of %d: %s\n", rank_, size_, message.c_str());
  std::fflush(stderr);
#ifdef DEPTHMOT_HAVE_MPI
  if (impl_) MPI_Abort(MPI_COMM_WORLD, 1);
#endif
  std::_Exit(1);
}

void ProcessGroup::wait_for(void* request, const std::string& what) {
#ifdef DEPTHMOT_HAVE_MPI
  auto* req = static_cast<MPI_Request*>(request);
  const auto t0 = std::chrono::steady_clock::now();
  for (int spins = 0;; ++spins) {
    int done = 0;
    MPI_Test(req, &done, MPI_STATUS_IGNORE);
    if (done) return;
    if (interrupt_ && interrupt_->load() != 0)
      abort("stopped by signal " + std::to_string(interrupt_->load()) + " while waiting for " + what +
            " (a launcher stops every rank when one dies)");
    const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (waited > timeout_s_)
      abort("no reply within " + std::to_string(int(timeout_s_)) + " s while waiting for " + what +
            ": another rank died or hangs; stopping every rank");
    // Spin briefly (the usual wait is short), then leave the core to the other ranks.
    if (spins > 2000) std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
#else
  (void)request, (void)what;
#endif
}

void ProcessGroup::allreduce_sum(double* data, int64_t n, const std::string& what) {
  if (size_ == 1) return;
#ifdef DEPTHMOT_HAVE_MPI
  MPI_Request req;
  MPI_Iallreduce(MPI_IN_PLACE, data, int(n), MPI_DOUBLE, MPI_SUM, impl_->comm, &req);
  wait_for(&req, what);
#else
  (void)data, (void)n, (void)what;
#endif
}

void ProcessGroup::broadcast(void* data, int64_t bytes, int root, const std::string& what) {
  if (size_ == 1) return;
#ifdef DEPTHMOT_HAVE_MPI
  constexpr int64_t kChunk = int64_t(1) << 30;  // MPI counts are int
  for (int64_t off = 0; off < bytes; off += kChunk) {
    MPI_Request req;
    MPI_Ibcast(static_cast<char*>(data) + off, int(std::min(kChunk, bytes - off)), MPI_BYTE, root,
               impl_->comm, &req);
    wait_for(&req, what);
  }
#else
  (void)data, (void)bytes, (void)root, (void)what;
#endif
}

void ProcessGroup::barrier(const std::string& what) {
  if (size_ == 1) return;
#ifdef DEPTHMOT_HAVE_MPI
  MPI_Request req;
  MPI_Ibarrier(impl_->comm, &req);
  wait_for(&req, what);
#else
  (void)what;
#endif
}

int ProcessGroup::start_allreduce_sum(void* data, int64_t n, core::DType dtype) {
  if (dtype != core::DType::Float32 && dtype != core::DType::Float64)
    throw std::invalid_argument(std::string("[allreduce] expected Float32 or Float64 data, got ") +
                                core::dtype_name(dtype));
  if (n > (int64_t(1) << 31) - 1)
    throw std::invalid_argument("[allreduce] expected at most 2^31 - 1 elements, got " + std::to_string(n));
  if (size_ == 1) return -1;
#ifdef DEPTHMOT_HAVE_MPI
  MPI_Request req;
  MPI_Iallreduce(MPI_IN_PLACE, data, int(n), dtype == core::DType::Float32 ? MPI_FLOAT : MPI_DOUBLE, MPI_SUM,
                 impl_->comm, &req);
  impl_->pending[impl_->next_handle] = req;
  return impl_->next_handle++;
#else
  (void)data;
  return -1;
#endif
}

bool ProcessGroup::test(int handle) {
  if (handle < 0) return true;
#ifdef DEPTHMOT_HAVE_MPI
  const auto it = impl_->pending.find(handle);
  if (it == impl_->pending.end()) return true;
  int done = 0;
  MPI_Test(&it->second, &done, MPI_STATUS_IGNORE);
  if (done) impl_->pending.erase(it);
  return done != 0;
#else
  return true;
#endif
}

void ProcessGroup::wait(int handle, const std::string& what) {
  if (handle < 0) return;
#ifdef DEPTHMOT_HAVE_MPI
  const auto it = impl_->pending.find(handle);
  if (it == impl_->pending.end()) return;
  wait_for(&it->second, what);
  impl_->pending.erase(it);
#else
  (void)what;
#endif
}

DistributedRuntime::DistributedRuntime(int* argc, char*** argv) {
  const int launched = launcher_world_size();
#ifdef DEPTHMOT_HAVE_MPI
  if (launched <= 1 && std::getenv("OMPI_COMM_WORLD_SIZE") == nullptr) return;
  int provided = 0;
  // glibc maps every block over 32 MB afresh and unmaps it on free; MPI's temporary buffers of a large sum
  // would then pay a page fault per 4 kB on every step (measured: 8x slower sums of 100 MB here).
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided);
  initialized_ = true;
  world_.impl_ = std::make_unique<ProcessGroup::Impl>();
  world_.impl_->comm = MPI_COMM_WORLD;
  MPI_Comm_rank(MPI_COMM_WORLD, &world_.rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &world_.size_);
#else
  (void)argc, (void)argv;
  if (launched > 1)
    throw std::runtime_error("started by a launcher with " + std::to_string(launched) +
                             " processes, but this binary was built without MPI (cmake -DDEPTHMOT_MPI=ON "
                             "with libopenmpi-dev installed): each process would train alone");
#endif
}

DistributedRuntime::~DistributedRuntime() {
#ifdef DEPTHMOT_HAVE_MPI
  world_ = ProcessGroup();
  if (initialized_) MPI_Finalize();
#endif
}

void broadcast_tensors(ProcessGroup& group, const std::vector<core::Tensor>& tensors, int root,
                       const std::string& what) {
  if (group.size() == 1) return;
  int64_t bytes = 0;
  for (const core::Tensor& t : tensors) {
    if (!t.is_contiguous())
      throw std::invalid_argument("[broadcast_tensors] expected contiguous tensors, got a strided one");
    bytes += t.numel() * int64_t(core::dtype_size(t.dtype()));
  }
  std::vector<char> buffer(static_cast<size_t>(bytes));
  int64_t off = 0;
  for (const core::Tensor& t : tensors) {
    const int64_t n = t.numel() * int64_t(core::dtype_size(t.dtype()));
    if (group.rank() == root) std::memcpy(buffer.data() + off, t.raw_data(), size_t(n));
    off += n;
  }
  group.broadcast(buffer.data(), bytes, root, what);
  off = 0;
  for (const core::Tensor& t : tensors) {
    const int64_t n = t.numel() * int64_t(core::dtype_size(t.dtype()));
    if (group.rank() != root) std::memcpy(t.raw_data(), buffer.data() + off, size_t(n));
    off += n;
  }
}

int convert_sync_batchnorm(nn::Module& module, ProcessGroup& group) {
  auto reduce = std::make_shared<const core::StatsAllReduce>([&group](double* data, int64_t n) {
    group.allreduce_sum(data, n, "the statistics of a synchronised BatchNorm");
  });
  int converted = 0;
  std::vector<nn::Module*> stack = {&module};
  while (!stack.empty()) {
    nn::Module* m = stack.back();
    stack.pop_back();
    if (auto* bn = dynamic_cast<nn::BatchNorm2d*>(m)) {
      bn->sync = reduce;
      ++converted;
    }
    for (const auto& [name, child] : m->named_children()) stack.push_back(child.get());
  }
  return converted;
}

// ---- GradientReducer -----------------------------------------------------------------------------------

GradientReducer::GradientReducer(ProcessGroup& group, std::vector<core::Tensor> params, int64_t bucket_bytes)
    : group_(group), params_(std::move(params)) {
  if (bucket_bytes < 1) throw std::invalid_argument("[GradientReducer] expected bucket_bytes >= 1");
  constexpr int64_t kFirstBucketBytes = int64_t(1) << 20;
  bucket_of_.assign(params_.size(), -1);
  int64_t bytes = 0;
  for (int64_t i = int64_t(params_.size()) - 1; i >= 0; --i) {
    const core::Tensor& p = params_[size_t(i)];
    if (!p.requires_grad() || !p.is_leaf())
      throw std::invalid_argument("[GradientReducer] expected leaves that require grad, got parameter " +
                                  std::to_string(i) + " that is not");
    const int64_t cap = buckets_.size() <= 1 ? kFirstBucketBytes : bucket_bytes;
    const int64_t p_bytes = p.numel() * int64_t(core::dtype_size(p.dtype()));
    if (buckets_.empty() || buckets_.back().dtype != p.dtype() || (bytes > 0 && bytes + p_bytes > cap)) {
      buckets_.emplace_back();
      buckets_.back().dtype = p.dtype();
      bytes = 0;
    }
    Bucket& b = buckets_.back();
    bucket_of_[size_t(i)] = int64_t(buckets_.size()) - 1;
    b.params.push_back(i);
    b.offsets.push_back(b.numel);
    b.numel += p.numel();
    bytes += p_bytes;
  }
  for (Bucket& b : buckets_) {
    b.buffer = core::zeros({b.numel + int64_t(b.params.size())}, b.dtype);
    b.expected = int64_t(b.params.size());
  }
  for (size_t i = 0; i < params_.size(); ++i)
    params_[i].register_post_accumulate_grad_hook([this, i](const core::Tensor&) { on_ready(int64_t(i)); });
}

GradientReducer::~GradientReducer() {
  for (const core::Tensor& p : params_) p.clear_post_accumulate_grad_hooks();
}

void GradientReducer::begin() {
  for (Bucket& b : buckets_) b.ready = 0, b.handle = -1, b.late = false;
  ready_ms_.assign(buckets_.size(), -1.0);
  begin_ms_ = core::now_ms();
  next_start_ = 0;
  started_in_backward_ = 0;
  in_step_ = true;
}

void GradientReducer::on_ready(int64_t param) {
  if (!in_step_) return;
  const int64_t bi = bucket_of_[size_t(param)];
  Bucket& b = buckets_[size_t(bi)];
  ++b.ready;
  if (size_t(bi) < next_start_) {
    b.late = true;  // started without this gradient: finish() sums the bucket again
  } else if (b.ready == b.expected) {
    ready_ms_[size_t(bi)] = core::now_ms() - begin_ms_;
    const size_t before = next_start_;
    start_ready_buckets(false);
    started_in_backward_ += int64_t(next_start_ - before);
  }
  for (size_t k = 0; k < next_start_; ++k) group_.test(buckets_[k].handle);
}

void GradientReducer::pack(Bucket& b) {
  core::NoGradGuard no_grad;
  const size_t es = core::dtype_size(b.dtype);
  char* base = static_cast<char*>(b.buffer.raw_data());
  for (size_t k = 0; k < b.params.size(); ++k) {
    const core::Tensor g = params_[size_t(b.params[k])].grad();
    char* dst = base + size_t(b.offsets[k]) * es;
    const int64_t n = params_[size_t(b.params[k])].numel();
    if (g.defined()) {
      const core::Tensor c = g.contiguous();
      std::memcpy(dst, c.raw_data(), size_t(n) * es);
    } else {
      std::memset(dst, 0, size_t(n) * es);
    }
    const double present = g.defined() ? 1.0 : 0.0;
    char* flag = base + size_t(b.numel + int64_t(k)) * es;
    if (b.dtype == core::DType::Float32) {
      const float f = float(present);
      std::memcpy(flag, &f, sizeof f);
    } else {
      std::memcpy(flag, &present, sizeof present);
    }
  }
}

void GradientReducer::start_ready_buckets(bool all) {
  while (next_start_ < buckets_.size()) {
    Bucket& b = buckets_[next_start_];
    if (!all && b.ready < b.expected) break;
    pack(b);
    b.handle = group_.start_allreduce_sum(b.buffer.raw_data(), b.buffer.numel(), b.dtype);
    ++next_start_;
  }
}

void GradientReducer::finish() {
  if (!in_step_) throw std::logic_error("[GradientReducer] finish() without begin()");
  in_step_ = false;
  const double t0 = core::now_ms();
  finish_called_ms_ = t0 - begin_ms_;
  start_ready_buckets(true);
  core::NoGradGuard no_grad;
  const double inv = 1.0 / group_.size();
  for (size_t bi = 0; bi < buckets_.size(); ++bi)
    group_.wait(buckets_[bi].handle, "the gradient sum of bucket " + std::to_string(bi) + " of " +
                                         std::to_string(buckets_.size()));
  // A gradient that came after its bucket had started (on any rank): that bucket is summed again.
  std::vector<double> late(buckets_.size());
  for (size_t bi = 0; bi < buckets_.size(); ++bi) late[bi] = buckets_[bi].late ? 1.0 : 0.0;
  group_.allreduce_sum(late.data(), int64_t(late.size()), "the late-gradient flags");
  for (size_t bi = 0; bi < buckets_.size(); ++bi) {
    Bucket& b = buckets_[bi];
    // The next step expects what came in this one: parameters without a gradient (unused heads) no
    // longer hold their bucket back.
    b.expected = b.ready;
    if (late[bi] > 0) {
      pack(b);
      group_.wait(group_.start_allreduce_sum(b.buffer.raw_data(), b.buffer.numel(), b.dtype),
                  "the second gradient sum of bucket " + std::to_string(bi));
    }
    const core::Tensor flags = b.buffer.narrow(0, b.numel, int64_t(b.params.size())).to(core::DType::Float64);
    const std::vector<double> present = flags.contiguous().to_vector<double>();
    for (size_t k = 0; k < b.params.size(); ++k) {
      const core::Tensor& p = params_[size_t(b.params[k])];
      if (present[k] == 0) {
        p.reset_grad();
        continue;
      }
      const core::Tensor avg = b.buffer.narrow(0, b.offsets[k], p.numel()).reshape(p.sizes()) * inv;
      p.set_grad(avg.contiguous());
    }
  }
  wait_ms_ = core::now_ms() - t0;
}

LossNormalizers global_normalizers(const DetBatch& mine, ProcessGroup& group, const std::string& what) {
  const LossNormalizers n = batch_normalizers(mine);
  std::array<double, 3> counts = {n.num_pos, n.num_mask, n.num_ids};
  group.allreduce_sum(counts.data(), 3, what);
  return {counts[0], counts[1], counts[2], double(group.size())};
}

}  // namespace depthmot::train
