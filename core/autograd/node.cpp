#include "core/autograd/node.h"

#include <atomic>
#include <stdexcept>

#include "core/autograd/anomaly.h"
#include "core/autograd/grad_mode.h"
#include "core/check.h"

namespace depthmot::core {
namespace {

thread_local bool grad_mode = true;
std::atomic<uint64_t> next_sequence_nr{0};

// Nodes (and backward functions) whose destruction was deferred by ~Node.
struct Graveyard {
  bool draining = false;
  std::vector<std::shared_ptr<Node>> nodes;
  std::vector<BackwardFn> fns;
};
thread_local Graveyard graveyard;

}  // namespace

std::shared_ptr<Node> gradient_edge(const Tensor& t) {
  TensorImpl* impl = t.impl();
  if (impl->grad_fn) return impl->grad_fn;
  if (auto acc = impl->grad_accumulator.lock()) return acc;
  std::weak_ptr<TensorImpl> leaf = t.impl_ptr();
  auto acc = std::make_shared<Node>(
      "AccumulateGrad",
      [leaf](const Tensor& g) {
        if (auto impl = leaf.lock()) {
          if (!impl->grad) {
            impl->grad = g.clone().impl_ptr();  // a private copy: g may alias other gradients
          } else {
            Tensor(impl->grad).add_(g);
          }
          if (!impl->post_accumulate_grad_hooks.empty()) {
            const Tensor leaf_handle(impl);
            for (const auto& hook : impl->post_accumulate_grad_hooks) hook(leaf_handle);
          }
        }
        return std::vector<Tensor>{};
      },
      std::vector<Edge>{}, std::vector<InputMeta>{}, /*is_sink=*/true);
  impl->grad_accumulator = acc;
  return acc;
}

bool grad_mode_enabled() {
  return grad_mode;
}
void set_grad_mode(bool enabled) {
  grad_mode = enabled;
}

Node::Node(std::string name, BackwardFn fn, std::vector<Edge> next_edges, std::vector<InputMeta> inputs,
           bool is_sink)
    : name_(std::move(name)),
      fn_(std::move(fn)),
      next_edges_(std::move(next_edges)),
      inputs_(std::move(inputs)),
      sequence_nr_(next_sequence_nr++),
      is_sink_(is_sink) {}

SavedTensor::SavedTensor(const Tensor& t) {
  if (!t.defined()) return;
  tensor_ = t.detach();
  version_ = t.storage()->version();
}

const Tensor& SavedTensor::get() const {
  if (tensor_.defined() && tensor_.storage()->version() != version_)
    throw std::runtime_error(
        "[backward] expected saved tensors unchanged since the forward, got one of shape " +
        shape_str(tensor_.sizes()) + " modified by an in-place operation (version " +
        std::to_string(tensor_.storage()->version()) + ", saved at " + std::to_string(version_) + ")");
  return tensor_;
}

Node::~Node() {
  // Destroying a long chain recursively would overflow the stack: park the predecessors and drain them
  // one at a time from the outermost destructor.
  Graveyard& g = graveyard;
  for (auto& e : next_edges_)
    if (e.node) g.nodes.push_back(std::move(e.node));
  if (fn_) g.fns.push_back(std::move(fn_));
  if (g.draining) return;
  g.draining = true;
  while (!g.nodes.empty() || !g.fns.empty()) {
    if (!g.fns.empty()) {
      BackwardFn f = std::move(g.fns.back());
      g.fns.pop_back();
      continue;  // f dies here, possibly parking more
    }
    std::shared_ptr<Node> n = std::move(g.nodes.back());
    g.nodes.pop_back();
    n.reset();
  }
  g.draining = false;
}

std::vector<Tensor> Node::apply(const Tensor& grad_output) {
  if (!fn_)
    throw std::runtime_error(
        "[backward] expected a graph that still holds its saved tensors, got node " + name_ +
        " already freed: backward through the graph a second time needs retain_graph=true "
        "in the first call");
  return fn_(grad_output);
}

void Node::release() {
  if (is_sink_) return;
  BackwardFn dead = std::move(fn_);
  fn_ = nullptr;
}

bool needs_grad(const std::vector<Tensor>& inputs) {
  if (!grad_mode_enabled()) return false;
  for (const Tensor& t : inputs)
    if (t.defined() && t.requires_grad()) return true;
  return false;
}

bool needs_grad(std::initializer_list<Tensor> inputs) {
  if (!grad_mode_enabled()) return false;
  for (const Tensor& t : inputs)
    if (t.defined() && t.requires_grad()) return true;
  return false;
}

Tensor record(const char* name, const Tensor& output, const std::vector<Tensor>& inputs, BackwardFn fn) {
  if (!needs_grad(inputs)) return output;
  if (anomaly_detection_enabled()) check_anomaly("forward", name, "its output", output, inputs);
  std::vector<Edge> edges;
  std::vector<InputMeta> metas;
  edges.reserve(inputs.size());
  metas.reserve(inputs.size());
  for (const Tensor& in : inputs) {
    bool req = in.defined() && in.requires_grad();
    edges.push_back(Edge{req ? gradient_edge(in) : nullptr});
    metas.push_back(in.defined() ? InputMeta{in.sizes(), in.dtype()} : InputMeta{{}, DType::Float32});
  }
  Tensor result = output;
  for (const Tensor& in : inputs)
    if (in.defined() && in.impl() == output.impl()) result = output.detach();
  TensorImpl* out = result.impl();
  out->grad_fn = std::make_shared<Node>(name, std::move(fn), std::move(edges), std::move(metas));
  out->requires_grad = true;
  return result;
}

Tensor record(const char* name, const Tensor& output, std::initializer_list<Tensor> inputs, BackwardFn fn) {
  if (!needs_grad(inputs)) return output;
  return record(name, output, std::vector<Tensor>(inputs), std::move(fn));
}

}  // namespace depthmot::core
