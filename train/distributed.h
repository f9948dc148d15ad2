#pragma once
// Data parallelism over MPI (PyTorch's torch.distributed with DistributedDataParallel, on Debian's OpenMPI):
// the process group of a run started by mpirun or srun, collectives that give up after a timeout, and the
// gradient reducer that averages gradients in buckets while backward still runs.
//
// A binary built with MPI (CMake option DEPTHMOT_MPI, on when MPI is found) and started by a launcher
// (OMPI_COMM_WORLD_SIZE, PMIX_RANK or PMI_RANK in the environment) joins the launcher's world; started
// alone, it is a world of one and makes no MPI call, so a plain run is unchanged. Only the thread that
// created the DistributedRuntime calls MPI (MPI_THREAD_FUNNELED): backward, whose leaf hooks start the
// reductions, runs on it.
//
// Every rank must call the collectives of a group in the same order. A wait longer than the group's timeout,
// or a stop signal during a wait (the launcher sends SIGTERM to all ranks when one dies), aborts the whole
// job (MPI_Abort) with a message naming this rank and what it waited for; files are written atomically, so
// the last checkpoint stays intact.
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "nn/module.h"
#include "train/losses.h"

namespace depthmot::train {

/// True when this binary was built with MPI.
bool mpi_available();

class ProcessGroup {
 public:
  /// A world of one process: every collective returns at once.
  ProcessGroup();
  ~ProcessGroup();
  ProcessGroup(ProcessGroup&&) noexcept;
  ProcessGroup& operator=(ProcessGroup&&) noexcept;

  int rank() const { return rank_; }
  int size() const { return size_; }
  /// The same processes with collectives independent of this group's (MPI_Comm_dup): synchronised
  /// BatchNorm reduces its statistics on one while the gradient buckets are in flight on the other.
  ProcessGroup duplicate() const;

  /// How long a collective may wait (default 1800 s, PyTorch's); it must cover rank 0's validation.
  void set_timeout(double seconds) { timeout_s_ = seconds; }
  double timeout() const { return timeout_s_; }
  /// A flag (a signal number when non-zero) polled during waits: set, the job is aborted.
  void set_interrupt(const std::atomic<int>* flag) { interrupt_ = flag; }

  /// In-place sums over the ranks (Float64 data; `what` names the collective in a timeout message).
  void allreduce_sum(double* data, int64_t n, const std::string& what);
  /// Root's bytes to every rank.
  void broadcast(void* data, int64_t bytes, int root, const std::string& what);
  void barrier(const std::string& what);

  /// A nonblocking in-place sum of float (Float32) or double (Float64) data; returns its handle.
  int start_allreduce_sum(void* data, int64_t n, core::DType dtype);
  /// Lets pending nonblocking sums progress (MPI progresses them inside MPI calls); true when `handle`
  /// is done.
  bool test(int handle);
  void wait(int handle, const std::string& what);

  /// Prints "rank R: message" and ends every rank of the job (exit status 1).
  [[noreturn]] void abort(const std::string& message) const;

 private:
  friend class DistributedRuntime;
  struct Impl;
  void wait_for(void* request, const std::string& what);
  std::unique_ptr<Impl> impl_;
  int rank_ = 0, size_ = 1;
  double timeout_s_ = 1800;
  const std::atomic<int>* interrupt_ = nullptr;
};

/// Joins the launcher's world for its lifetime (MPI_Init_thread / MPI_Finalize) when there is one; else a
/// world of one. Throws std::runtime_error when a launcher started several processes but the binary was
/// built without MPI (each would train alone into the same folder).
class DistributedRuntime {
 public:
  DistributedRuntime(int* argc, char*** argv);
  ~DistributedRuntime();
  DistributedRuntime(const DistributedRuntime&) = delete;
  DistributedRuntime& operator=(const DistributedRuntime&) = delete;
  ProcessGroup& world() { return world_; }

 private:
  bool initialized_ = false;
  ProcessGroup world_;
};

/// The launcher's process count from the environment (1 without a launcher).
int launcher_world_size();

/// Root's values of `tensors` (contiguous, any dtype, same shapes on every rank) written into every rank's.
void broadcast_tensors(ProcessGroup& group, const std::vector<core::Tensor>& tensors, int root,
                       const std::string& what);

/// The detection losses' denominators of the whole global batch: this rank's batch_normalizers(mine)
/// summed over `group`, with ranks = its size (LossNormalizers). Every rank must call it at the same step.
LossNormalizers global_normalizers(const DetBatch& mine, ProcessGroup& group, const std::string& what);

/// torch.nn.SyncBatchNorm.convert_sync_batchnorm: every BatchNorm2d of `module` reduces its training
/// statistics over `group`, which must outlive the module's forward and backward passes (use a
/// duplicate() of the gradients' group). Returns the number of layers converted.
int convert_sync_batchnorm(nn::Module& module, ProcessGroup& group);

/// DistributedDataParallel's reducer. The parameters are packed into buckets in reverse order (the order
/// their gradients become final in backward), the first of at most 1 MiB, then up to `bucket_bytes` each,
/// one dtype per bucket. A hook on every parameter (Tensor::register_post_accumulate_grad_hook) counts its
/// bucket's ready gradients; a full bucket is copied into its buffer and its sum over the ranks started at
/// once, buckets always in the same order on every rank, so that communication overlaps the rest of
/// backward. finish() starts what is left (a gradient this rank has not got counts as zeros), waits, and
/// writes the average (sum / world size) into every grad; a parameter no rank has a gradient for keeps
/// none, as in a single process. Each bucket carries one presence count per parameter for that. As DDP's
/// find_unused_parameters, a bucket waits in a step only for the gradients that came in the step before
/// (all of them in the first), so unused parameters do not hold it back; a gradient that still comes
/// after its bucket started (on any rank, agreed by one small sum) has the bucket summed again.
class GradientReducer {
 public:
  GradientReducer(ProcessGroup& group, std::vector<core::Tensor> params, int64_t bucket_bytes = 25 << 20);
  ~GradientReducer();  // removes the hooks (all post-accumulate hooks of the parameters)
  GradientReducer(const GradientReducer&) = delete;
  GradientReducer& operator=(const GradientReducer&) = delete;

  /// Call before backward.
  void begin();
  /// Call after backward: every rank's grads then hold the average.
  void finish();

  int64_t num_buckets() const { return int64_t(buckets_.size()); }
  /// The parameter indices (into the constructor's list) of bucket b, in packing order.
  const std::vector<int64_t>& bucket(int64_t b) const { return buckets_.at(size_t(b)).params; }
  /// Buckets started from a hook (during backward) in the last step; the rest were started by finish().
  int64_t started_in_backward() const { return started_in_backward_; }
  /// Milliseconds finish() spent waiting for the sums, in the last step.
  double wait_ms() const { return wait_ms_; }
  /// The last step's profile, in milliseconds after begin(): when each bucket's gradients were all ready
  /// (its start may wait for earlier buckets), and when finish() was called (the end of backward).
  const std::vector<double>& ready_ms() const { return ready_ms_; }
  double finish_called_ms() const { return finish_called_ms_; }
  /// Bytes of bucket b's gradients.
  int64_t bucket_bytes(int64_t b) const {
    return buckets_.at(size_t(b)).numel * int64_t(core::dtype_size(buckets_[size_t(b)].dtype));
  }

 private:
  struct Bucket {
    std::vector<int64_t> params;
    std::vector<int64_t> offsets;  // element offset of each parameter in the buffer
    int64_t numel = 0;             // gradient elements (the presence counts follow)
    core::DType dtype = core::DType::Float32;
    core::Tensor buffer;   // [numel + params.size()]
    int64_t ready = 0;     // gradients that came in this step
    int64_t expected = 0;  // gradients that came in the last step (all of them before the first)
    bool late = false;     // one came after the bucket had started
    int handle = -1;
  };
  void on_ready(int64_t param);
  void start_ready_buckets(bool all);
  void pack(Bucket& b);

  ProcessGroup& group_;
  std::vector<core::Tensor> params_;
  std::vector<Bucket> buckets_;
  std::vector<int64_t> bucket_of_;
  size_t next_start_ = 0;
  bool in_step_ = false;
  int64_t started_in_backward_ = 0;
  double wait_ms_ = 0, begin_ms_ = 0, finish_called_ms_ = 0;
  std::vector<double> ready_ms_;
};

}  // namespace depthmot::train
