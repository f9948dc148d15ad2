#pragma once
// Optimisers (torch.optim.Adam, torch.optim.AdamW, torch.optim.SGD), learning-rate schedules
// (torch.optim.lr_scheduler.LinearLR / MultiStepLR / CosineAnnealingLR closed forms, FairMOT's --lr-step)
// and gradient clipping (torch.nn.utils.clip_grad_norm_).
//
// The update rules follow PyTorch's single-tensor code path (foreach=False, maximize=False,
// amsgrad=False) operation by operation in the parameter's dtype, so float32 results agree with PyTorch
// to rounding. Parameters are numbered across groups in order (group 0's first parameter is 0), as in
// torch.optim.Optimizer.state_dict(). Arguments are checked at construction: failures throw
// std::invalid_argument("[Adam] expected lr >= 0, got -1").

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace depthmot::train {

/// A set of parameters sharing a learning rate and a weight decay (a torch.optim param_group).
/// `base_lr` is the rate a schedule scales (torch's "initial_lr"); the optimiser sets it to `lr` at
/// construction when it is negative (the default).
struct ParamGroup {
  std::string name;
  std::vector<core::Tensor> params;
  double lr = 1e-3;
  double weight_decay = 0.0;
  double base_lr = -1.0;
};

/// What the optimisers share: the groups, the per-parameter state, zero_grad, schedules and state I/O.
class Optimizer {
 public:
  virtual ~Optimizer() = default;
  Optimizer(const Optimizer&) = delete;
  Optimizer& operator=(const Optimizer&) = delete;

  /// One update of every parameter that has a gradient (parameters whose grad() is undefined are skipped
  /// and get no state, as in PyTorch). Runs without recording a graph.
  virtual void step() = 0;
  /// Drops every parameter's gradient (torch's zero_grad(set_to_none=True)).
  void zero_grad();

  std::vector<ParamGroup>& param_groups() { return groups_; }
  const std::vector<ParamGroup>& param_groups() const { return groups_; }
  /// Sets every group's lr to base_lr * factor (what a scheduler's step does).
  void set_lr_factor(double factor);
  /// The number of parameters over all groups.
  int64_t num_params() const { return int64_t(flat_.size()); }

  /// The state as tensors with torch-like dotted names: "state.<i>.<key>" for each parameter i that has
  /// state (Adam / AdamW: exp_avg, exp_avg_sq in the parameter's dtype and shape, step a 0-dim float32
  /// as in torch 1.13; SGD: momentum_buffer) and "param_groups.<g>.lr" / "param_groups.<g>.base_lr"
  /// (0-dim float64) for every group. The tensors are copies. Write it with core::io::save_safetensors.
  std::map<std::string, core::Tensor> state_dict() const;
  /// Replaces the state by copies of `state` (as written by state_dict). Checks first, changing nothing
  /// on failure, that every name is known (a parameter index in range, a key of this optimiser, a group
  /// index in range), that each parameter's keys are complete, that shapes and dtypes match, and that
  /// every group's lr is present; throws std::invalid_argument("[<Name>.load_state_dict] expected ...,
  /// got ...") listing every mismatch. Continuing after a load gives the same bits as never stopping.
  void load_state_dict(const std::map<std::string, core::Tensor>& state);

  /// The optimiser's name in messages: "Adam", "AdamW" or "SGD".
  const std::string& name() const { return name_; }

 protected:
  Optimizer(std::string name, std::vector<ParamGroup> groups);
  /// A state key: its name and whether it is a scalar float32 step counter (else shaped like the param).
  struct StateKey {
    std::string key;
    bool is_step;
  };
  virtual std::vector<StateKey> state_keys() const = 0;

  std::string name_;
  std::vector<ParamGroup> groups_;
  /// Per flat parameter: its group and its state (empty until its first update).
  struct Slot {
    core::Tensor param;
    size_t group;
    std::map<std::string, core::Tensor> state;
  };
  std::vector<Slot> flat_;
};

/// torch.optim.Adam (amsgrad=False) and, with `decoupled`, torch.optim.AdamW. Per parameter with
/// gradient g, in this order (all tensor arithmetic in the parameter's dtype, scalars as PyTorch rounds
/// them to it):
///   step += 1
///   Adam:  g = g + weight_decay * p                     (only when weight_decay != 0)
///   AdamW: p = p * (1 - lr * weight_decay)
///   exp_avg = exp_avg * beta1 + (1 - beta1) * g
///   exp_avg_sq = exp_avg_sq * beta2 + (1 - beta2) * g * g
///   bias_correction1 = 1 - beta1^step, bias_correction2 = 1 - beta2^step       (double)
///   step_size = lr / bias_correction1
///   denom = sqrt(exp_avg_sq) / sqrt(bias_correction2) + eps
///   p = p + (-step_size) * exp_avg / denom
struct AdamOptions {
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  bool decoupled = false;  // AdamW
};

class Adam : public Optimizer {
 public:
  /// Throws std::invalid_argument for a negative lr / eps / weight_decay, a beta outside [0, 1), no
  /// parameters, a parameter listed twice, an undefined, non-floating or non-contiguous parameter.
  explicit Adam(std::vector<ParamGroup> groups, AdamOptions options = {});
  void step() override;
  const AdamOptions& options() const { return options_; }

 protected:
  std::vector<StateKey> state_keys() const override;

 private:
  AdamOptions options_;
};

/// torch.optim.AdamW: Adam with decoupled weight decay (options.decoupled is forced on).
class AdamW : public Adam {
 public:
  explicit AdamW(std::vector<ParamGroup> groups, AdamOptions options = {});
};

/// torch.optim.SGD. Per parameter with gradient g:
///   g = g + weight_decay * p                            (only when weight_decay != 0)
///   if momentum != 0:
///     buf = clone(g) on the first update, else buf = buf * momentum + (1 - dampening) * g
///     g = nesterov ? g + momentum * buf : buf
///   p = p + (-lr) * g
struct SgdOptions {
  double momentum = 0.0;
  double dampening = 0.0;
  bool nesterov = false;
};

class SGD : public Optimizer {
 public:
  /// Throws std::invalid_argument for a negative lr / momentum / weight_decay, Nesterov without
  /// momentum > 0 and dampening == 0, and the parameter-set errors of Adam.
  explicit SGD(std::vector<ParamGroup> groups, SgdOptions options = {});
  void step() override;
  const SgdOptions& options() const { return options_; }

 protected:
  std::vector<StateKey> state_keys() const override;

 private:
  SgdOptions options_;
};

/// A learning-rate factor as a function of time: an optional linear warm-up multiplied by a decay
/// (torch's ChainedScheduler of LinearLR with MultiStepLR or CosineAnnealingLR, in closed form).
/// factor(t) = warmup(t) * decay(t), with
///   warmup(t) = start + (1 - start) * min(t, N) / N       (LinearLR; 1 when N == 0)
///   step:   decay(t) = gamma ^ (number of milestones <= t)  (MultiStepLR; FairMOT's --lr-step)
///   cosine: decay(t) = m + (1 - m) * (1 + cos(pi * min(t, T) / T)) / 2  (CosineAnnealingLR's closed form
///           with eta_min = m * base_lr)
/// t counts completed steps (or epochs) from 0; FairMOT's 1-based epoch e uses t = e - 1, so
/// step_decay({20, 27}) gives 1 for its epochs 1..20, 0.1 for 21..27 and 0.01 from 28 on.
/// factor(warmup_t, decay_t) lets the warm-up run on iterations while the decay runs on epochs.
class LrSchedule {
 public:
  LrSchedule() = default;  // constant 1
  static LrSchedule constant() { return LrSchedule(); }
  /// Throws std::invalid_argument for a negative milestone, milestones out of order, gamma <= 0.
  static LrSchedule step_decay(std::vector<int64_t> milestones, double gamma = 0.1);
  /// FairMOT's --lr-step text ("20,27"; empty for none); throws std::invalid_argument on anything else.
  static LrSchedule parse_lr_step(const std::string& text, double gamma = 0.1);
  /// Throws std::invalid_argument for t_max < 1 or min_factor outside [0, 1].
  static LrSchedule cosine(int64_t t_max, double min_factor = 0.0);
  /// This schedule with a linear warm-up over `steps` from `start_factor` (in (0, 1]) to 1.
  LrSchedule with_warmup(int64_t steps, double start_factor) const;

  double factor(int64_t t) const { return factor(t, t); }
  double factor(int64_t warmup_t, int64_t decay_t) const;

 private:
  enum class Kind { Constant, Step, Cosine };
  Kind kind_ = Kind::Constant;
  std::vector<int64_t> milestones_;
  double gamma_ = 0.1;
  int64_t t_max_ = 1;
  double min_factor_ = 0.0;
  int64_t warmup_steps_ = 0;
  double warmup_start_ = 1.0;
};

/// torch.nn.utils.clip_grad_norm_: the total norm of the gradients of `params` (those without one are
/// ignored) is the `norm_type`-norm of the per-tensor norms (norm_type may be INFINITY: the largest
/// |g|); when clip_coef = max_norm / (total_norm + 1e-6) < 1 every gradient is multiplied by it (in its
/// dtype). Norms are accumulated in double; for float32 gradients clip_coef is then rounded as PyTorch
/// computes it on its float32 norm, (1 / (float(total_norm) + 1e-6)) * max_norm in float32. Returns the
/// total norm (0 when no parameter has a gradient).
/// A non-finite total norm is returned as it is and the gradients are left unchanged (the caller is
/// expected to stop; PyTorch would multiply them by NaN or 0). Throws std::invalid_argument for
/// max_norm < 0 or norm_type <= 0.
double clip_grad_norm(const std::vector<core::Tensor>& params, double max_norm, double norm_type = 2.0);

/// Every parameter of every group, in order.
std::vector<core::Tensor> all_params(const std::vector<ParamGroup>& groups);

}  // namespace depthmot::train
