#include "core/autograd/anomaly.h"

#include <atomic>
#include <cmath>
#include <stdexcept>

#include "core/shape.h"

namespace depthmot::core {

namespace {
std::atomic<bool> g_anomaly{false};
}  // namespace

bool anomaly_detection_enabled() {
  return g_anomaly.load(std::memory_order_relaxed);
}

void set_anomaly_detection(bool enabled) {
  g_anomaly.store(enabled, std::memory_order_relaxed);
}

std::string first_non_finite(const Tensor& t) {
  if (!t.defined() || !is_floating(t.dtype())) return "";
  const Tensor c = t.contiguous();
  std::string found;
  dispatch_floating(c.dtype(), "detect_anomaly", [&](auto tag) {
    using T = decltype(tag);
    const T* p = c.data<T>();
    for (int64_t i = 0, n = c.numel(); i < n; ++i)
      if (!std::isfinite(p[i])) {
        found = std::string(std::isnan(p[i]) ? "nan"
                            : p[i] > 0       ? "inf"
                                             : "-inf") +
                " at element " + std::to_string(i) + " of " + shape_str(c.sizes());
        return;
      }
  });
  return found;
}

void check_anomaly(const char* pass, const std::string& op, const std::string& what, const Tensor& value,
                   const std::vector<Tensor>& inputs) {
  const std::string bad = first_non_finite(value);
  if (bad.empty()) return;
  std::string from = "from finite inputs";
  for (size_t i = 0; i < inputs.size(); ++i)
    if (const std::string in = first_non_finite(inputs[i]); !in.empty()) {
      from = "but its input " + std::to_string(i) + " was already non-finite (" + in + ")";
      break;
    }
  throw std::runtime_error("[detect_anomaly] " + std::string(pass) + ": " + op +
                           " produced a non-finite value in " + what + " (" + bad + ") " + from);
}

}  // namespace depthmot::core
