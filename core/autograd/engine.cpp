#include "core/autograd/engine.h"

#include <algorithm>
#include <queue>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>

#include "core/autograd/anomaly.h"
#include "core/autograd/grad_mode.h"
#include "core/autograd/node.h"
#include "core/check.h"
#include "core/ops/elementwise.h"
#include "core/ops/reduce.h"
#include "core/profiler.h"

namespace depthmot::core {

Tensor sum_to(const Tensor& grad, const Shape& sizes) {
  if (grad.sizes() == sizes) return grad;
  DM_CHECK(int64_t(sizes.size()) <= grad.dim(), "sum_to", "expected a target shape with at most ", grad.dim(),
           " dims, got ", sizes, " for gradient ", grad.sizes());
  int64_t lead = grad.dim() - int64_t(sizes.size());
  std::vector<int64_t> dims;
  for (int64_t d = 0; d < grad.dim(); ++d) {
    if (d < lead) {
      dims.push_back(d);
      continue;
    }
    int64_t want = sizes[d - lead];
    DM_CHECK(want == grad.size(d) || want == 1, "sum_to", "expected a shape ", grad.sizes(),
             " broadcasts from, got ", sizes);
    if (want == 1 && grad.size(d) != 1) dims.push_back(d);
  }
  Tensor s = dims.empty() ? grad : sum(grad, dims, /*keepdim=*/true);
  return s.reshape(sizes);
}

void run_backward(const std::vector<Tensor>& roots, const std::vector<Tensor>& grads, bool retain_graph) {
  DM_CHECK(roots.size() == grads.size(), "backward", "expected one gradient per root, got ", grads.size(),
           " for ", roots.size(), " roots");
  NoGradGuard no_grad;
  profiler::PhaseGuard phase(profiler::Phase::Backward);

  // A leaf root seeds its own AccumulateGrad node.
  std::vector<std::pair<Node*, Tensor>> seeds;
  std::vector<std::shared_ptr<Node>> keep_alive;
  for (size_t i = 0; i < roots.size(); ++i) {
    const Tensor& r = roots[i];
    DM_CHECK(r.requires_grad(), "backward", "expected roots that require grad, got root ", i,
             " that does not");
    DM_CHECK(grads[i].sizes() == r.sizes() && grads[i].dtype() == r.dtype(), "backward",
             "expected a gradient of shape ", r.sizes(), " and dtype ", dtype_name(r.dtype()), " for root ",
             i, ", got ", grads[i].sizes(), " and ", dtype_name(grads[i].dtype()));
    std::shared_ptr<Node> n = gradient_edge(r);
    keep_alive.push_back(n);
    seeds.emplace_back(n.get(), grads[i]);
  }

  // Count, for every reachable node, how many edges point at it (iterative DFS).
  std::unordered_map<Node*, int64_t> dependencies;
  std::unordered_set<Node*> seen;
  std::vector<Node*> stack;
  for (auto& [n, g] : seeds)
    if (seen.insert(n).second) stack.push_back(n);
  while (!stack.empty()) {
    Node* n = stack.back();
    stack.pop_back();
    for (const Edge& e : n->next_edges()) {
      if (!e.node) continue;
      ++dependencies[e.node.get()];
      if (seen.insert(e.node.get()).second) stack.push_back(e.node.get());
    }
  }

  std::unordered_map<Node*, Tensor> buffers;
  auto accumulate = [&](Node* n, const Tensor& g) {
    auto it = buffers.find(n);
    if (it == buffers.end()) {
      buffers.emplace(n, g);
    } else if (!it->second.defined()) {
      it->second = g;
    } else if (it->second.impl_ptr().use_count() == 1 && it->second.storage().use_count() == 1 &&
               it->second.is_contiguous() && it->second.sizes() == g.sizes() &&
               it->second.dtype() == g.dtype()) {
      // The sum so far is referenced by nothing else (no other handle, view, saved tensor or node's
      // gradient shares it): add into it instead of allocating a third buffer.
      it->second.add_(g);
    } else {
      it->second = add(it->second, g);
    }
  };
  std::vector<Node*> ready;
  for (auto& [n, g] : seeds) {
    accumulate(n, g);
  }
  for (auto& [n, g] : seeds)
    if (dependencies[n] == 0 && std::find(ready.begin(), ready.end(), n) == ready.end()) ready.push_back(n);

  // PyTorch's order: of the ready nodes, the one created last runs first, and nodes without inputs that
  // need a gradient (a leaf's AccumulateGrad above all) before any. A leaf's gradient is then final, and
  // its hooks run (data parallelism starts its bucket's sum), at the earliest point of the pass.
  auto later = [](Node* a, Node* b) {
    const bool sa = a->next_edges().empty(), sb = b->next_edges().empty();
    return sa != sb ? sb : a->sequence_nr() < b->sequence_nr();
  };
  std::priority_queue<Node*, std::vector<Node*>, decltype(later)> queue(later, std::move(ready));
  auto push_ready = [&](Node* n) { queue.push(n); };
  while (!queue.empty()) {
    Node* n = queue.top();
    queue.pop();
    Tensor g;
    if (auto it = buffers.find(n); it != buffers.end()) {
      g = std::move(it->second);
      buffers.erase(it);
    }
    std::vector<Tensor> outs;
    if (g.defined()) {
      DM_PROFILE_OP(n->name().c_str());
      outs = n->apply(g);
      if (anomaly_detection_enabled())
        for (size_t i = 0; i < outs.size(); ++i)
          check_anomaly("backward", n->name(), "the gradient for its input " + std::to_string(i), outs[i],
                        {g});
      if (!retain_graph) n->release();
      if (outs.size() != n->next_edges().size() && !n->next_edges().empty())
        throw std::logic_error("[backward] " + n->name() + " returned " + std::to_string(outs.size()) +
                               " gradients for " + std::to_string(n->next_edges().size()) + " inputs");
    }
    const auto& edges = n->next_edges();
    for (size_t i = 0; i < edges.size(); ++i) {
      Node* next = edges[i].node.get();
      if (!next) continue;
      if (i < outs.size() && outs[i].defined()) {
        const InputMeta& meta = n->inputs()[i];
        if (outs[i].sizes() != meta.sizes || outs[i].dtype() != meta.dtype)
          throw std::logic_error("[backward] " + n->name() + " returned a gradient of shape " +
                                 shape_str(outs[i].sizes()) + " " + dtype_name(outs[i].dtype()) +
                                 " for input " + std::to_string(i) + " of shape " + shape_str(meta.sizes) +
                                 " " + dtype_name(meta.dtype));
        accumulate(next, outs[i]);
      }
      if (--dependencies[next] == 0) push_ready(next);
    }
  }
}

}  // namespace depthmot::core
