#include "train/optim.h"

#include <omp.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <set>
#include <sstream>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/check.h"
#include "core/profiler.h"

// This file is compiled with -ffp-contract=off (train/CMakeLists.txt): every a + b * c below rounds twice
// unless written as std::fma, which is where PyTorch's vectorised CPU kernels fuse (add with alpha).

namespace depthmot::train {

namespace {
constexpr int64_t kParallelElements = 1 << 15;  // below, a parallel region costs more than it saves
}  // namespace

using core::DType;
using core::Tensor;

namespace {

template <class T>
struct AdamConsts {
  T wd, decay, b1, one_minus_b1, b2, one_minus_b2, bc2, eps, neg_step;
};

// One thread's share of an Adam update: a serial loop over restrict pointers with the constants by value, so
// that it vectorises (inside an OpenMP region shared locals are read through pointers that may alias).
// kMode: 0 no weight decay, 1 L2 (Adam), 2 decoupled (AdamW).
template <class T, int kMode>
void adam_update(int64_t n, T* __restrict p, const T* __restrict g, T* __restrict m, T* __restrict v,
                 const AdamConsts<T> c) {
  for (int64_t j = 0; j < n; ++j) {
    T gj = g[j], pj = p[j];
    if constexpr (kMode == 2) pj = pj * c.decay;            // param.mul_(1 - lr * weight_decay)
    if constexpr (kMode == 1) gj = std::fma(pj, c.wd, gj);  // grad.add(param, alpha=weight_decay)
    const T mj =
        std::fma(gj, c.one_minus_b1, m[j] * c.b1);  // exp_avg.mul_(beta1).add_(grad, alpha=1 - beta1)
    T vj = v[j] * c.b2;                             // exp_avg_sq.mul_(beta2)
    vj = vj + c.one_minus_b2 * gj * gj;             //   .addcmul_(grad, grad, value=1 - beta2)
    const T denom = std::sqrt(vj) / c.bc2 + c.eps;  // (exp_avg_sq.sqrt() / bc2_sqrt).add_(eps)
    m[j] = mj;
    v[j] = vj;
    p[j] = pj + c.neg_step * mj / denom;  // param.addcdiv_(exp_avg, denom, value=-step_size)
  }
}

// fn(begin, end) over one contiguous share of [0, n) per thread (one call when n < min_parallel).
template <class Fn>
void split_elements(int64_t n, Fn&& fn, int64_t min_parallel = kParallelElements) {
  if (n < min_parallel || omp_get_max_threads() == 1 || omp_in_parallel()) {
    fn(int64_t(0), n);
    return;
  }
#pragma omp parallel
  {
    const int nt = omp_get_num_threads(), t = omp_get_thread_num();
    const int64_t begin = n * t / nt, end = n * (t + 1) / nt;
    if (begin < end) fn(begin, end);
  }
}

std::string group_label(size_t g, const ParamGroup& group) {
  return core::str_cat(" in group ", g, group.name.empty() ? "" : " ('" + group.name + "')");
}

/// The gradient of `p` as a contiguous tensor of p's dtype, or an undefined tensor.
Tensor grad_of(const std::string& op, const Tensor& p) {
  Tensor g = p.grad();
  if (!g.defined()) return g;
  DM_CHECK(g.dtype() == p.dtype() && g.sizes() == p.sizes(), op.c_str(),
           "expected a gradient of the parameter's dtype and shape, got ", core::dtype_name(g.dtype()), " ",
           g.sizes(), " for a ", core::dtype_name(p.dtype()), " ", p.sizes(), " parameter");
  return g.is_contiguous() ? g : g.contiguous();
}

template <class Fn>
void dispatch_float(DType dtype, Fn&& fn) {
  if (dtype == DType::Float32) {
    fn(float{});
  } else {
    fn(double{});
  }
}

bool parse_index(const std::string& text, size_t& out) {
  if (text.empty() || text.size() > 9) return false;
  auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc() && ptr == text.data() + text.size() && (text == "0" || text[0] != '0');
}

Tensor double_scalar(double v) {
  return core::scalar_tensor(v, DType::Float64);
}

}  // namespace

// ---- Optimizer -----------------------------------------------------------------------------------------

Optimizer::Optimizer(std::string name, std::vector<ParamGroup> groups)
    : name_(std::move(name)), groups_(std::move(groups)) {
  const char* op = name_.c_str();
  std::map<const core::TensorImpl*, size_t> seen;
  for (size_t g = 0; g < groups_.size(); ++g) {
    ParamGroup& group = groups_[g];
    DM_CHECK(group.lr >= 0, op, "expected lr >= 0, got ", group.lr, group_label(g, group));
    DM_CHECK(group.weight_decay >= 0, op, "expected weight_decay >= 0, got ", group.weight_decay,
             group_label(g, group));
    if (group.base_lr < 0) group.base_lr = group.lr;
    for (const Tensor& p : group.params) {
      const size_t i = flat_.size();
      DM_CHECK(p.defined(), op, "expected defined parameters, got an undefined tensor as parameter ", i,
               group_label(g, group));
      DM_CHECK(core::is_floating(p.dtype()), op, "expected a floating-point parameter, got ",
               core::dtype_name(p.dtype()), " as parameter ", i, group_label(g, group));
      DM_CHECK(p.is_contiguous(), op, "expected a contiguous parameter, got strides ", p.strides(),
               " for shape ", p.sizes(), " as parameter ", i, group_label(g, group));
      auto [it, fresh] = seen.emplace(p.impl(), i);
      DM_CHECK(fresh, op, "expected each parameter once, got parameter ", it->second, " again as parameter ",
               i, group_label(g, group));
      flat_.push_back(Slot{p, g, {}});
    }
  }
  DM_CHECK(!flat_.empty(), op, "expected at least one parameter, got ", groups_.size(),
           " groups holding none");
}

void Optimizer::zero_grad() {
  for (const Slot& s : flat_) s.param.reset_grad();
}

void Optimizer::set_lr_factor(double factor) {
  for (ParamGroup& g : groups_) g.lr = g.base_lr * factor;
}

std::map<std::string, Tensor> Optimizer::state_dict() const {
  core::NoGradGuard no_grad;
  std::map<std::string, Tensor> out;
  for (size_t i = 0; i < flat_.size(); ++i) {
    for (const auto& [key, t] : flat_[i].state) out[core::str_cat("state.", i, ".", key)] = t.clone();
  }
  for (size_t g = 0; g < groups_.size(); ++g) {
    out[core::str_cat("param_groups.", g, ".lr")] = double_scalar(groups_[g].lr);
    out[core::str_cat("param_groups.", g, ".base_lr")] = double_scalar(groups_[g].base_lr);
  }
  return out;
}

void Optimizer::load_state_dict(const std::map<std::string, Tensor>& state) {
  const std::vector<StateKey> keys = state_keys();
  std::vector<std::string> errors;
  std::vector<std::set<std::string>> present(flat_.size());
  std::vector<std::set<std::string>> group_present(groups_.size());
  for (const auto& [name, t] : state) {
    const size_t dot1 = name.find('.');
    const size_t dot2 = dot1 == std::string::npos ? dot1 : name.find('.', dot1 + 1);
    if (dot2 == std::string::npos) {
      errors.push_back("unknown name '" + name + "'");
      continue;
    }
    const std::string section = name.substr(0, dot1);
    const std::string index_text = name.substr(dot1 + 1, dot2 - dot1 - 1);
    const std::string field = name.substr(dot2 + 1);
    size_t index = 0;
    if (!parse_index(index_text, index) || (section != "state" && section != "param_groups")) {
      errors.push_back("unknown name '" + name + "'");
      continue;
    }
    if (!t.defined()) {
      errors.push_back("'" + name + "' is undefined");
      continue;
    }
    if (section == "state") {
      if (index >= flat_.size()) {
        errors.push_back(core::str_cat("'", name, "' names parameter ", index, " of ", flat_.size()));
        continue;
      }
      auto k = std::find_if(keys.begin(), keys.end(), [&](const StateKey& s) { return s.key == field; });
      if (k == keys.end()) {
        errors.push_back("unknown state key '" + name + "'");
        continue;
      }
      present[index].insert(field);  // present even when malformed: reported once, not also as missing
      const Tensor& p = flat_[index].param;
      const core::Shape want_shape = k->is_step ? core::Shape{} : p.sizes();
      const DType want_dtype = k->is_step ? DType::Float32 : p.dtype();
      if (t.sizes() != want_shape || t.dtype() != want_dtype) {
        errors.push_back(core::str_cat("'", name, "' is ", core::dtype_name(t.dtype()), " ", t.sizes(),
                                       " where ", core::dtype_name(want_dtype), " ", want_shape,
                                       " is expected"));
        continue;
      }
    } else {
      if (index >= groups_.size()) {
        errors.push_back(core::str_cat("'", name, "' names group ", index, " of ", groups_.size()));
        continue;
      }
      if (field != "lr" && field != "base_lr") {
        errors.push_back("unknown group key '" + name + "'");
        continue;
      }
      group_present[index].insert(field);
      if (t.numel() != 1 || t.dim() != 0 || !core::is_floating(t.dtype())) {
        errors.push_back(core::str_cat("'", name, "' is ", core::dtype_name(t.dtype()), " ", t.sizes(),
                                       " where a 0-dim floating tensor is expected"));
        continue;
      }
    }
  }
  for (size_t i = 0; i < flat_.size(); ++i) {
    if (present[i].empty()) continue;
    for (const StateKey& k : keys) {
      if (!present[i].count(k.key)) errors.push_back(core::str_cat("'state.", i, ".", k.key, "' is missing"));
    }
  }
  for (size_t g = 0; g < groups_.size(); ++g) {
    for (const char* field : {"lr", "base_lr"}) {
      if (!group_present[g].count(field))
        errors.push_back(core::str_cat("'param_groups.", g, ".", field, "' is missing"));
    }
  }
  if (!errors.empty()) {
    std::ostringstream list;
    for (size_t e = 0; e < errors.size(); ++e) list << (e ? "; " : "") << errors[e];
    core::throw_invalid(
        (name_ + ".load_state_dict").c_str(),
        core::str_cat("expected the state of this ", name_, " (", flat_.size(), " parameters in ",
                      groups_.size(), " groups), got ", errors.size(), " mismatches: ", list.str()));
  }
  core::NoGradGuard no_grad;
  for (size_t i = 0; i < flat_.size(); ++i) {
    flat_[i].state.clear();
    for (const std::string& key : present[i])
      flat_[i].state[key] = state.at(core::str_cat("state.", i, ".", key)).clone();
  }
  for (size_t g = 0; g < groups_.size(); ++g) {
    groups_[g].lr = state.at(core::str_cat("param_groups.", g, ".lr")).item();
    groups_[g].base_lr = state.at(core::str_cat("param_groups.", g, ".base_lr")).item();
  }
}

std::vector<Tensor> all_params(const std::vector<ParamGroup>& groups) {
  std::vector<Tensor> out;
  for (const ParamGroup& g : groups) out.insert(out.end(), g.params.begin(), g.params.end());
  return out;
}

// ---- Adam / AdamW ----------------------------------------------------------------------------------

namespace {
std::vector<ParamGroup> check_adam(const char* op, std::vector<ParamGroup> groups, const AdamOptions& o) {
  DM_CHECK(o.eps >= 0, op, "expected eps >= 0, got ", o.eps);
  DM_CHECK(o.beta1 >= 0 && o.beta1 < 1, op, "expected beta1 in [0, 1), got ", o.beta1);
  DM_CHECK(o.beta2 >= 0 && o.beta2 < 1, op, "expected beta2 in [0, 1), got ", o.beta2);
  return groups;
}
}  // namespace

Adam::Adam(std::vector<ParamGroup> groups, AdamOptions options)
    : Optimizer(options.decoupled ? "AdamW" : "Adam",
                check_adam(options.decoupled ? "AdamW" : "Adam", std::move(groups), options)),
      options_(options) {}

AdamW::AdamW(std::vector<ParamGroup> groups, AdamOptions options)
    : Adam(std::move(groups), [&] {
        options.decoupled = true;
        return options;
      }()) {}

std::vector<Optimizer::StateKey> Adam::state_keys() const {
  return {{"exp_avg", false}, {"exp_avg_sq", false}, {"step", true}};
}

void Adam::step() {
  core::NoGradGuard no_grad;
  core::profiler::PhaseGuard phase(core::profiler::Phase::Optimizer);
  DM_PROFILE_OP("Adam.step");
  const AdamOptions& o = options_;
  for (Slot& slot : flat_) {
    const Tensor g = grad_of(name_, slot.param);
    if (!g.defined()) continue;
    const ParamGroup& group = groups_[slot.group];
    if (slot.state.empty()) {
      slot.state["step"] = core::scalar_tensor(0.0, DType::Float32);
      slot.state["exp_avg"] = core::zeros_like(slot.param);
      slot.state["exp_avg_sq"] = core::zeros_like(slot.param);
    }
    // torch 1.13 keeps the step as a float32 tensor: step_t += 1, then step_t.item().
    float* step_t = slot.state["step"].data<float>();
    *step_t += 1.0f;
    const double step = *step_t;
    const double lr = group.lr, wd = group.weight_decay;
    const double bias_correction1 = 1 - std::pow(o.beta1, step);
    const double bias_correction2 = 1 - std::pow(o.beta2, step);
    const double step_size = lr / bias_correction1;
    const double bias_correction2_sqrt = std::sqrt(bias_correction2);
    const int64_t n = slot.param.numel();
    dispatch_float(slot.param.dtype(), [&](auto tag) {
      using T = decltype(tag);
      T* p = slot.param.data<T>();
      const T* gr = g.data<T>();
      T* m = slot.state["exp_avg"].data<T>();
      T* v = slot.state["exp_avg_sq"].data<T>();
      const T wd_t = T(wd), decay = T(1 - lr * wd);
      const T b1 = T(o.beta1), one_minus_b1 = T(1 - o.beta1);
      const T b2 = T(o.beta2), one_minus_b2 = T(1 - o.beta2);
      const T bc2 = T(bias_correction2_sqrt), eps = T(o.eps), neg_step = T(-step_size);
      const AdamConsts<T> c{wd_t, decay, b1, one_minus_b1, b2, one_minus_b2, bc2, eps, neg_step};
      const int mode = o.decoupled ? 2 : (wd != 0 ? 1 : 0);
      // Elements are independent: any split over threads gives the same result.
      split_elements(n, [&](int64_t begin, int64_t end) {
        const int64_t k = end - begin;
        if (mode == 2) adam_update<T, 2>(k, p + begin, gr + begin, m + begin, v + begin, c);
        if (mode == 1) adam_update<T, 1>(k, p + begin, gr + begin, m + begin, v + begin, c);
        if (mode == 0) adam_update<T, 0>(k, p + begin, gr + begin, m + begin, v + begin, c);
      });
    });
  }
}

// ---- SGD -------------------------------------------------------------------------------------------

namespace {
std::vector<ParamGroup> check_sgd(std::vector<ParamGroup> groups, const SgdOptions& o) {
  DM_CHECK(o.momentum >= 0, "SGD", "expected momentum >= 0, got ", o.momentum);
  DM_CHECK(!o.nesterov || (o.momentum > 0 && o.dampening == 0), "SGD",
           "expected momentum > 0 and dampening == 0 with Nesterov, got momentum ", o.momentum,
           " and dampening ", o.dampening);
  return groups;
}
}  // namespace

SGD::SGD(std::vector<ParamGroup> groups, SgdOptions options)
    : Optimizer("SGD", check_sgd(std::move(groups), options)), options_(options) {}

std::vector<Optimizer::StateKey> SGD::state_keys() const {
  return {{"momentum_buffer", false}};
}

void SGD::step() {
  core::NoGradGuard no_grad;
  core::profiler::PhaseGuard phase(core::profiler::Phase::Optimizer);
  DM_PROFILE_OP("SGD.step");
  const SgdOptions& o = options_;
  for (Slot& slot : flat_) {
    const Tensor g = grad_of(name_, slot.param);
    if (!g.defined()) continue;
    const ParamGroup& group = groups_[slot.group];
    const bool first = o.momentum != 0 && slot.state.empty();
    if (first) slot.state["momentum_buffer"] = core::empty_like(slot.param);
    const int64_t n = slot.param.numel();
    dispatch_float(slot.param.dtype(), [&](auto tag) {
      using T = decltype(tag);
      T* p = slot.param.data<T>();
      const T* gr = g.data<T>();
      T* buf = o.momentum != 0 ? slot.state["momentum_buffer"].data<T>() : nullptr;
      const T wd = T(group.weight_decay), mom = T(o.momentum), one_minus_damp = T(1 - o.dampening);
      const T neg_lr = T(-group.lr);
#pragma omp parallel for schedule(static) if (n >= kParallelElements)
      for (int64_t j = 0; j < n; ++j) {
        T d = gr[j];
        if (group.weight_decay != 0) d = std::fma(p[j], wd, d);  // d_p.add(param, alpha=weight_decay)
        if (buf) {
          // First update: buf = clone(d_p); later buf.mul_(momentum).add_(d_p, alpha=1 - dampening).
          buf[j] = first ? d : std::fma(d, one_minus_damp, buf[j] * mom);
          d = o.nesterov ? std::fma(buf[j], mom, d) : buf[j];  // d_p.add(buf, alpha=momentum)
        }
        p[j] = std::fma(d, neg_lr, p[j]);  // param.add_(d_p, alpha=-lr)
      }
    });
  }
}

// ---- LrSchedule ------------------------------------------------------------------------------------

LrSchedule LrSchedule::step_decay(std::vector<int64_t> milestones, double gamma) {
  DM_CHECK(gamma > 0, "LrSchedule", "expected gamma > 0, got ", gamma);
  for (size_t i = 0; i < milestones.size(); ++i) {
    DM_CHECK(milestones[i] >= 0, "LrSchedule", "expected milestones >= 0, got ", milestones[i]);
    DM_CHECK(i == 0 || milestones[i] > milestones[i - 1], "LrSchedule",
             "expected increasing milestones, got ", milestones[i - 1], " before ", milestones[i]);
  }
  LrSchedule s;
  s.kind_ = Kind::Step;
  s.milestones_ = std::move(milestones);
  s.gamma_ = gamma;
  return s;
}

LrSchedule LrSchedule::parse_lr_step(const std::string& text, double gamma) {
  std::vector<int64_t> milestones;
  size_t begin = 0;
  while (!text.empty() && begin <= text.size()) {
    const size_t end = std::min(text.find(',', begin), text.size());
    const std::string item = text.substr(begin, end - begin);
    int64_t value = 0;
    auto [ptr, ec] = std::from_chars(item.data(), item.data() + item.size(), value);
    DM_CHECK(!item.empty() && ec == std::errc() && ptr == item.data() + item.size(), "LrSchedule",
             "expected --lr-step as comma-separated epochs like \"20,27\", got \"", text, "\"");
    milestones.push_back(value);
    begin = end + 1;
  }
  return step_decay(std::move(milestones), gamma);
}

LrSchedule LrSchedule::cosine(int64_t t_max, double min_factor) {
  DM_CHECK(t_max >= 1, "LrSchedule", "expected t_max >= 1, got ", t_max);
  DM_CHECK(min_factor >= 0 && min_factor <= 1, "LrSchedule", "expected min_factor in [0, 1], got ",
           min_factor);
  LrSchedule s;
  s.kind_ = Kind::Cosine;
  s.t_max_ = t_max;
  s.min_factor_ = min_factor;
  return s;
}

LrSchedule LrSchedule::with_warmup(int64_t steps, double start_factor) const {
  DM_CHECK(steps >= 0, "LrSchedule", "expected warm-up steps >= 0, got ", steps);
  DM_CHECK(start_factor > 0 && start_factor <= 1, "LrSchedule",
           "expected a warm-up start_factor in (0, 1], got ", start_factor);
  LrSchedule s = *this;
  s.warmup_steps_ = steps;
  s.warmup_start_ = start_factor;
  return s;
}

double LrSchedule::factor(int64_t warmup_t, int64_t decay_t) const {
  DM_CHECK(warmup_t >= 0 && decay_t >= 0, "LrSchedule", "expected t >= 0, got ", std::min(warmup_t, decay_t));
  double warm = 1.0;
  if (warmup_steps_ > 0) {
    warm = warmup_start_ +
           (1.0 - warmup_start_) * double(std::min(warmup_t, warmup_steps_)) / double(warmup_steps_);
  }
  double decay = 1.0;
  if (kind_ == Kind::Step) {
    const auto passed =
        std::upper_bound(milestones_.begin(), milestones_.end(), decay_t) - milestones_.begin();
    decay = std::pow(gamma_, double(passed));
  } else if (kind_ == Kind::Cosine) {
    const double t = double(std::min(decay_t, t_max_));
    decay = min_factor_ + (1.0 - min_factor_) * (1.0 + std::cos(M_PI * t / double(t_max_))) / 2.0;
  }
  return warm * decay;
}

// ---- clip_grad_norm --------------------------------------------------------------------------------

namespace {

constexpr int64_t kNormLanes = 32, kNormBlock = 1 << 14;

// Sum of x^2 over one block in kNormLanes double accumulators (element j feeds lane j % kNormLanes).
template <class T>
double block_squares(const T* __restrict x, int64_t n) {
  double lanes[kNormLanes] = {};
  int64_t i = 0;
  for (; i + kNormLanes <= n; i += kNormLanes)
    for (int64_t j = 0; j < kNormLanes; ++j) lanes[j] += double(x[i + j]) * double(x[i + j]);
  for (int64_t j = 0; i + j < n; ++j) lanes[j] += double(x[i + j]) * double(x[i + j]);
  for (int64_t w = kNormLanes / 2; w > 0; w /= 2)
    for (int64_t j = 0; j < w; ++j) lanes[j] += lanes[j + w];
  return lanes[0];
}

// Sum of squares in double: blocks in parallel, their sums added in block order, so the result does not
// depend on the thread count.
template <class T>
double sum_squares(const T* x, int64_t n) {
  const int64_t blocks = (n + kNormBlock - 1) / kNormBlock;
  std::vector<double> part(size_t(blocks), 0.0);
  split_elements(
      blocks,
      [&](int64_t begin, int64_t end) {
        for (int64_t b = begin; b < end; ++b)
          part[size_t(b)] = block_squares(x + b * kNormBlock, std::min(kNormBlock, n - b * kNormBlock));
      },
      2);
  double total = 0;
  for (double v : part) total += v;
  return total;
}

}  // namespace

double clip_grad_norm(const std::vector<Tensor>& params, double max_norm, double norm_type) {
  DM_CHECK(max_norm >= 0, "clip_grad_norm", "expected max_norm >= 0, got ", max_norm);
  DM_CHECK(norm_type > 0, "clip_grad_norm", "expected norm_type > 0, got ", norm_type);
  const bool inf = std::isinf(norm_type);
  auto accumulate = [&](double acc, double x) {
    x = std::abs(x);
    if (inf) return std::max(acc, x);
    return acc + (norm_type == 2 ? x * x : std::pow(x, norm_type));
  };
  auto finish = [&](double acc) {
    if (inf) return acc;
    return norm_type == 2 ? std::sqrt(acc) : std::pow(acc, 1.0 / norm_type);
  };
  std::vector<Tensor> grads;
  double total_acc = 0;
  bool float32 = false;
  for (const Tensor& p : params) {
    if (!p.defined() || !p.grad().defined()) continue;
    const Tensor g = p.grad();
    DM_CHECK(core::is_floating(g.dtype()), "clip_grad_norm", "expected floating gradients, got ",
             core::dtype_name(g.dtype()));
    const Tensor c = g.contiguous();
    double acc = 0;
    dispatch_float(c.dtype(), [&](auto tag) {
      using T = decltype(tag);
      const T* d = c.data<T>();
      if (norm_type == 2) {
        acc = sum_squares(d, c.numel());
        return;
      }
      for (int64_t j = 0, n = c.numel(); j < n; ++j) acc = accumulate(acc, double(d[j]));
    });
    total_acc = accumulate(total_acc, finish(acc));
    float32 = float32 || g.dtype() == DType::Float32;
    grads.push_back(g);
  }
  if (grads.empty()) return 0.0;
  const double total = finish(total_acc);
  if (!std::isfinite(total)) return total;
  // torch computes clip_coef = max_norm / (total_norm + 1e-6) on the norm's tensor (float32 for float32
  // grads), where max_norm / t is t.reciprocal() * max_norm.
  double coef;
  if (float32) {
    coef = double((1.0f / (float(total) + float(1e-6))) * float(max_norm));
  } else {
    coef = (1.0 / (total + 1e-6)) * max_norm;
  }
  if (coef < 1) {
    core::NoGradGuard no_grad;
    for (const Tensor& g : grads) g.mul_(coef);
  }
  return total;
}

}  // namespace depthmot::train
