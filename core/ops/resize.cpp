#include "core/ops/resize.h"

#include <cmath>

#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/grid_sample.h"
#include "core/kernels/upsample.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

void check_input(const char* op, const Tensor& x) {
  DM_CHECK(x.defined(), op, "expected a defined input, got an undefined one");
  DM_CHECK(x.dim() == 4, op, "expected a 4-D input [N, C, H, W], got ", x.sizes());
  DM_CHECK(is_floating(x.dtype()), op, "expected a float32 or float64 tensor, got ", dtype_name(x.dtype()));
  DM_CHECK(x.size(2) > 0 && x.size(3) > 0, op, "expected non-empty spatial dims, got input ", x.sizes());
}

kernels::UpsampleParams sized_params(const char* op, const Tensor& x, std::array<int64_t, 2> size) {
  check_input(op, x);
  DM_CHECK(size[0] > 0 && size[1] > 0, op, "expected a positive output size, got ", Shape{size[0], size[1]},
           " for input ", x.sizes());
  kernels::UpsampleParams p;
  p.planes = x.size(0) * x.size(1);
  p.in_h = x.size(2);
  p.in_w = x.size(3);
  p.out_h = size[0];
  p.out_w = size[1];
  return p;
}

kernels::UpsampleParams scaled_params(const char* op, const Tensor& x, double scale_h, double scale_w) {
  check_input(op, x);
  DM_CHECK(std::isfinite(scale_h) && std::isfinite(scale_w) && scale_h > 0 && scale_w > 0, op,
           "expected positive scale factors, got ", scale_h, " and ", scale_w);
  // PyTorch truncates in * scale (in double) to get the output size.
  const int64_t out_h = int64_t(double(x.size(2)) * scale_h), out_w = int64_t(double(x.size(3)) * scale_w);
  DM_CHECK(out_h > 0 && out_w > 0, op, "expected an output of at least 1x1, got output size ",
           Shape{out_h, out_w}, " for input ", x.sizes(), " and scale factors ", scale_h, " and ", scale_w);
  kernels::UpsampleParams p = sized_params(op, x, {out_h, out_w});
  p.scale_h = scale_h;
  p.scale_w = scale_w;
  return p;
}

Tensor nearest(const Tensor& x, const kernels::UpsampleParams& p) {
  const Tensor xc = x.contiguous();
  Tensor y = empty({x.size(0), x.size(1), p.out_h, p.out_w}, x.dtype());
  dispatch_floating(x.dtype(), "upsample_nearest2d", [&](auto tag) {
    using T = decltype(tag);
    kernels::upsample_nearest2d_forward<T>(p, xc.data<T>(), y.data<T>());
  });
  return record("upsample_nearest2d", y, {x}, [p, sizes = x.sizes()](const Tensor& g) {
    const Tensor gc = g.contiguous();
    Tensor gx = empty(sizes, g.dtype());
    dispatch_floating(g.dtype(), "upsample_nearest2d_backward", [&](auto tag) {
      using T = decltype(tag);
      kernels::upsample_nearest2d_backward<T>(p, gc.data<T>(), gx.data<T>());
    });
    return std::vector<Tensor>{gx};
  });
}

Tensor bilinear(const Tensor& x, const kernels::UpsampleParams& p) {
  const Tensor xc = x.contiguous();
  Tensor y = empty({x.size(0), x.size(1), p.out_h, p.out_w}, x.dtype());
  dispatch_floating(x.dtype(), "upsample_bilinear2d", [&](auto tag) {
    using T = decltype(tag);
    kernels::upsample_bilinear2d_forward<T>(p, xc.data<T>(), y.data<T>());
  });
  return record("upsample_bilinear2d", y, {x}, [p, sizes = x.sizes()](const Tensor& g) {
    const Tensor gc = g.contiguous();
    Tensor gx = empty(sizes, g.dtype());
    dispatch_floating(g.dtype(), "upsample_bilinear2d_backward", [&](auto tag) {
      using T = decltype(tag);
      kernels::upsample_bilinear2d_backward<T>(p, gc.data<T>(), gx.data<T>());
    });
    return std::vector<Tensor>{gx};
  });
}

}  // namespace

Tensor upsample_nearest2d(const Tensor& x, std::array<int64_t, 2> size) {
  DM_PROFILE_OP("upsample_nearest2d");
  return nearest(x, sized_params("upsample_nearest2d", x, size));
}

Tensor upsample_nearest2d(const Tensor& x, double scale_h, double scale_w) {
  DM_PROFILE_OP("upsample_nearest2d");
  return nearest(x, scaled_params("upsample_nearest2d", x, scale_h, scale_w));
}

Tensor upsample_bilinear2d(const Tensor& x, std::array<int64_t, 2> size, bool align_corners) {
  DM_PROFILE_OP("upsample_bilinear2d");
  kernels::UpsampleParams p = sized_params("upsample_bilinear2d", x, size);
  p.align_corners = align_corners;
  return bilinear(x, p);
}

Tensor upsample_bilinear2d(const Tensor& x, double scale_h, double scale_w, bool align_corners) {
  DM_PROFILE_OP("upsample_bilinear2d");
  kernels::UpsampleParams p = scaled_params("upsample_bilinear2d", x, scale_h, scale_w);
  p.align_corners = align_corners;
  return bilinear(x, p);
}

Tensor grid_sample(const Tensor& input, const Tensor& grid, GridPadding padding, bool align_corners) {
  DM_PROFILE_OP("grid_sample");
  const char* op = "grid_sample";
  check_input(op, input);
  DM_CHECK(grid.defined(), op, "expected a defined grid, got an undefined one");
  DM_CHECK(grid.dim() == 4 && grid.size(0) == input.size(0) && grid.size(3) == 2, op,
           "expected a grid [N, H_out, W_out, 2] with N = ", input.size(0), " for input ", input.sizes(),
           ", got ", grid.sizes());
  DM_CHECK(grid.dtype() == input.dtype(), op, "expected input and grid of one dtype, got ",
           dtype_name(input.dtype()), " and ", dtype_name(grid.dtype()));
  // The kernel addresses a plane with 32-bit offsets (taps may lie 2 pixels outside it).
  DM_CHECK((input.size(2) + 2) * (input.size(3) + 2) < (int64_t(1) << 31), op,
           "expected an input plane of fewer than 2^31 elements, got input ", input.sizes());
  kernels::GridSampleParams p;
  p.n = input.size(0);
  p.c = input.size(1);
  p.in_h = input.size(2);
  p.in_w = input.size(3);
  p.out_h = grid.size(1);
  p.out_w = grid.size(2);
  p.border = padding == GridPadding::Border;
  p.align_corners = align_corners;
  const Tensor ic = input.contiguous(), gc = grid.contiguous();
  Tensor out = empty({p.n, p.c, p.out_h, p.out_w}, input.dtype());
  dispatch_floating(input.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    kernels::grid_sample_forward<T>(p, ic.data<T>(), gc.data<T>(), out.data<T>());
  });
  const bool need_input = input.requires_grad(), need_grid = grid.requires_grad();
  return record(op, out, {input, grid},
                [p, id = save(ic), gd = save(gc), need_input, need_grid](const Tensor& g) {
                  const Tensor go = g.contiguous();
                  const Tensor &in = id.get(), &gr = gd.get();
                  Tensor gi = need_input ? empty(in.sizes(), in.dtype()) : Tensor();
                  Tensor gg = need_grid ? empty(gr.sizes(), gr.dtype()) : Tensor();
                  dispatch_floating(in.dtype(), "grid_sample_backward", [&](auto tag) {
                    using T = decltype(tag);
                    kernels::grid_sample_backward<T>(p, go.data<T>(), in.data<T>(), gr.data<T>(),
                                                     need_input ? gi.data<T>() : nullptr,
                                                     need_grid ? gg.data<T>() : nullptr);
                  });
                  return std::vector<Tensor>{gi, gg};
                });
}

}  // namespace depthmot::core
