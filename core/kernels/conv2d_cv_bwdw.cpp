#include "core/kernels/conv2d_cv.h"

namespace depthmot::core::kernels {

bool conv2d_cv_backward_weight_applicable(const Conv2dParams&) {
  return false;  // the channel-vector backward-weight is not written yet
}

void conv2d_cv_backward_weight(const Conv2dParams&, const float*, const float*, float*) {}

}  // namespace depthmot::core::kernels
