#include "core/ops/shape_ops.h"

#include <algorithm>

#include "core/autograd/grad_mode.h"
#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/index.h"
#include "core/kernels/pad.h"
#include "core/profiler.h"

namespace depthmot::core {
namespace {

// PyTorch's legacy rule: 1-D empty tensors may appear among tensors of any shape and are skipped.
bool skipped_in_cat(const Tensor& t) {
  return t.dim() == 1 && t.size(0) == 0;
}

// Copies `src` into slot [offset, offset + src.size(dim)) of dim `dim` of the contiguous `out`.
void copy_into_slot(const Tensor& out, const Tensor& src, int64_t dim, int64_t offset) {
  if (src.numel() == 0) return;
  if (!src.is_contiguous()) {
    out.narrow(dim, offset, src.size(dim)).copy_(src);
    return;
  }
  // Both sides are [outer, len * inner] row blocks: one memcpy per outer index.
  const int64_t es = int64_t(dtype_size(src.dtype()));
  int64_t outer = 1, inner = 1;
  for (int64_t d = 0; d < dim; ++d) outer *= out.size(d);
  for (int64_t d = dim + 1; d < out.dim(); ++d) inner *= out.size(d);
  const int64_t block = src.size(dim) * inner * es;
  kernels::copy_rows(static_cast<char*>(out.raw_data()) + offset * inner * es,
                     static_cast<const char*>(src.raw_data()), outer, block, out.size(dim) * inner * es,
                     block);
}

struct CatLayout {
  Shape out_sizes;
  std::vector<int64_t> offsets;  // start of each input along dim (-1 when skipped)
};

// Checks the inputs of cat (already wrapped dim `d`, reference tensor `ref`) and lays out the output.
CatLayout cat_layout(const std::vector<Tensor>& tensors, const Tensor& ref, int64_t d, bool skip_legacy) {
  CatLayout l;
  l.out_sizes = ref.sizes();
  l.out_sizes[size_t(d)] = 0;
  for (const Tensor& t : tensors) {
    if (skip_legacy && skipped_in_cat(t)) {
      l.offsets.push_back(-1);
      continue;
    }
    DM_CHECK(t.dim() == ref.dim(), "cat", "expected tensors with the same number of dims, got ", ref.sizes(),
             " and ", t.sizes());
    for (int64_t k = 0; k < t.dim(); ++k)
      DM_CHECK(k == d || t.size(k) == ref.size(k), "cat",
               "expected tensors with matching sizes except in dim ", d, ", got ", ref.sizes(), " and ",
               t.sizes());
    l.offsets.push_back(l.out_sizes[size_t(d)]);
    l.out_sizes[size_t(d)] += t.size(d);
  }
  return l;
}

void check_list(const std::vector<Tensor>& tensors, const char* op) {
  DM_CHECK(!tensors.empty(), op, "expected a non-empty list of tensors, got an empty list");
  for (size_t i = 0; i < tensors.size(); ++i) {
    DM_CHECK(tensors[i].defined(), op, "expected defined tensors, got an undefined one at position ", i);
    DM_CHECK(tensors[i].dtype() == tensors[0].dtype(), op, "expected tensors of one dtype, got ",
             dtype_name(tensors[0].dtype()), " and ", dtype_name(tensors[i].dtype()), " at position ", i);
  }
}

std::vector<bool> requires_grad_flags(const std::vector<Tensor>& tensors) {
  std::vector<bool> flags;
  for (const Tensor& t : tensors) flags.push_back(t.requires_grad());
  return flags;
}

}  // namespace

Tensor cat(const std::vector<Tensor>& tensors, int64_t dim) {
  DM_PROFILE_OP("cat");
  check_list(tensors, "cat");
  const Tensor* ref = nullptr;
  for (size_t i = 0; i < tensors.size(); ++i) {
    DM_CHECK(tensors[i].dim() > 0, "cat",
             "expected tensors with at least one dim, got a 0-dim tensor at position ", i);
    if (!ref && !skipped_in_cat(tensors[i])) ref = &tensors[i];
  }
  const bool skip_legacy = ref != nullptr;  // when every input is [0], they are ordinary 1-D inputs
  if (!ref) ref = &tensors[0];
  const int64_t d = wrap_dim(dim, ref->dim(), "cat");
  CatLayout layout = cat_layout(tensors, *ref, d, skip_legacy);
  Tensor out = empty(layout.out_sizes, ref->dtype());
  for (size_t i = 0; i < tensors.size(); ++i)
    if (layout.offsets[i] >= 0) copy_into_slot(out, tensors[i].detach(), d, layout.offsets[i]);

  std::vector<Shape> in_sizes;
  for (const Tensor& t : tensors) in_sizes.push_back(t.sizes());
  return record(
      "cat", out, tensors,
      [d, offsets = layout.offsets, in_sizes, needs = requires_grad_flags(tensors)](const Tensor& g) {
        std::vector<Tensor> grads(in_sizes.size());
        for (size_t i = 0; i < grads.size(); ++i) {
          if (!needs[i]) continue;
          grads[i] = offsets[i] < 0 ? zeros(in_sizes[i], g.dtype())
                                    : g.narrow(d, offsets[i], in_sizes[i][size_t(d)]);
        }
        return grads;
      });
}

Tensor stack(const std::vector<Tensor>& tensors, int64_t dim) {
  DM_PROFILE_OP("stack");
  check_list(tensors, "stack");
  for (const Tensor& t : tensors)
    DM_CHECK(t.sizes() == tensors[0].sizes(), "stack", "expected tensors of one shape, got ",
             tensors[0].sizes(), " and ", t.sizes());
  const int64_t d = wrap_dim(dim, tensors[0].dim() + 1, "stack");
  Shape out_sizes = tensors[0].sizes();
  out_sizes.insert(out_sizes.begin() + d, int64_t(tensors.size()));
  Tensor out = empty(out_sizes, tensors[0].dtype());
  for (size_t i = 0; i < tensors.size(); ++i)
    copy_into_slot(out, tensors[i].detach().unsqueeze(d), d, int64_t(i));
  return record("stack", out, tensors, [d, needs = requires_grad_flags(tensors)](const Tensor& g) {
    std::vector<Tensor> grads(needs.size());
    for (size_t i = 0; i < grads.size(); ++i)
      if (needs[i]) grads[i] = g.select(d, int64_t(i));
    return grads;
  });
}

std::vector<Tensor> split_with_sizes(const Tensor& x, const std::vector<int64_t>& sizes, int64_t dim) {
  DM_CHECK(x.dim() > 0, "split_with_sizes", "expected a tensor with at least one dim, got ", x.sizes());
  const int64_t d = wrap_dim(dim, x.dim(), "split_with_sizes");
  int64_t total = 0;
  for (int64_t s : sizes) {
    DM_CHECK(s >= 0, "split_with_sizes", "expected non-negative sizes, got ", Shape(sizes));
    total += s;
  }
  DM_CHECK(total == x.size(d), "split_with_sizes", "expected sizes that sum to ", x.size(d), " (dim ", d,
           " of input ", x.sizes(), "), got ", Shape(sizes));
  std::vector<Tensor> pieces;
  int64_t start = 0;
  for (int64_t s : sizes) {
    pieces.push_back(x.narrow(d, start, s));
    start += s;
  }
  return pieces;
}

std::vector<Tensor> split(const Tensor& x, int64_t split_size, int64_t dim) {
  DM_CHECK(x.dim() > 0, "split", "expected a tensor with at least one dim, got ", x.sizes());
  const int64_t d = wrap_dim(dim, x.dim(), "split");
  const int64_t n = x.size(d);
  DM_CHECK(split_size > 0 || (split_size == 0 && n == 0), "split",
           "expected a positive split_size (0 only for an empty dim), got ", split_size, " for dim ", d,
           " of input ", x.sizes());
  const int64_t count = split_size == 0 ? 1 : std::max<int64_t>(1, (n + split_size - 1) / split_size);
  std::vector<Tensor> pieces;
  for (int64_t i = 0; i < count; ++i) {
    int64_t start = i * split_size;
    pieces.push_back(x.narrow(d, start, std::min(split_size, n - start)));
  }
  return pieces;
}

std::vector<Tensor> chunk(const Tensor& x, int64_t chunks, int64_t dim) {
  DM_CHECK(x.dim() > 0, "chunk", "expected a tensor with at least one dim, got ", x.sizes());
  DM_CHECK(chunks > 0, "chunk", "expected a positive number of chunks, got ", chunks);
  const int64_t d = wrap_dim(dim, x.dim(), "chunk");
  const int64_t n = x.size(d);
  // An empty dim still yields `chunks` (empty) pieces, as in PyTorch.
  if (n == 0) return split_with_sizes(x, std::vector<int64_t>(size_t(chunks), 0), d);
  return split(x, (n + chunks - 1) / chunks, d);
}

// ---- pad -----------------------------------------------------------------------------------------------

namespace {

// Dim padded by pair i of `pads` (pair 0 is the last dim).
int64_t padded_dim(const Tensor& x, size_t pair) {
  return x.dim() - 1 - int64_t(pair);
}

Tensor pad_constant(const Tensor& x, const std::vector<int64_t>& pads, double value) {
  Shape out_sizes = x.sizes();
  Tensor src = x.detach();  // the part of x that survives cropping
  bool grows = false;
  for (size_t i = 0; i < pads.size() / 2; ++i) {
    const int64_t d = padded_dim(x, i), l = pads[2 * i], r = pads[2 * i + 1], n = x.size(d);
    const int64_t kept = n + std::min<int64_t>(l, 0) + std::min<int64_t>(r, 0);
    DM_CHECK(kept >= 0, "pad", "expected negative pads that crop at most the input size ", n, " of dim ", d,
             ", got ", l, " and ", r);
    out_sizes[size_t(d)] = n + l + r;
    src = src.narrow(d, std::max<int64_t>(-l, 0), kept);
    grows = grows || l > 0 || r > 0;
  }
  Tensor out = grows ? full(out_sizes, value, x.dtype()) : empty(out_sizes, x.dtype());
  Tensor center = out;
  for (size_t i = 0; i < pads.size() / 2; ++i) {
    const int64_t d = padded_dim(x, i);
    center = center.narrow(d, std::max<int64_t>(pads[2 * i], 0), src.size(d));
  }
  center.copy_(src);
  return record("pad", out, {x}, [pads, in_sizes = x.sizes()](const Tensor& g) {
    // Cropping the padded border is a view; negative pads need zeros where the input was cropped.
    if (std::all_of(pads.begin(), pads.end(), [](int64_t p) { return p >= 0; })) {
      Tensor gi = g;
      for (size_t i = 0; i < pads.size() / 2; ++i) {
        const int64_t d = int64_t(in_sizes.size()) - 1 - int64_t(i);
        gi = gi.narrow(d, pads[2 * i], in_sizes[size_t(d)]);
      }
      return std::vector<Tensor>{gi};
    }
    std::vector<int64_t> back(pads.size());
    std::transform(pads.begin(), pads.end(), back.begin(), [](int64_t p) { return -p; });
    return std::vector<Tensor>{pad_constant(g, back, 0.0)};
  });
}

// Source position of output position o on a dim of size n padded by `left`.
int64_t source_index(int64_t o, int64_t left, int64_t n, PadMode mode) {
  const int64_t p = o - left;
  if (mode == PadMode::Replicate) return std::clamp<int64_t>(p, 0, n - 1);
  if (p < 0) return -p;
  if (p >= n) return 2 * (n - 1) - p;
  return p;
}

// Geometry slots 0..2 hold the padded dims outermost first, so pair i (dim -1 - i) lives in slot 2 - i.
void set_pad_strides(kernels::PadGeometry& g, const Shape& in_strides, const Shape& out_strides,
                     size_t pairs) {
  const size_t batch = in_strides.size() - pairs;
  g.in_batch_strides.assign(in_strides.begin(), in_strides.begin() + int64_t(batch));
  g.out_batch_strides.assign(out_strides.begin(), out_strides.begin() + int64_t(batch));
  for (size_t i = 0; i < pairs; ++i) {
    g.in_strides[2 - i] = in_strides[in_strides.size() - 1 - i];
    g.out_strides[2 - i] = out_strides[out_strides.size() - 1 - i];
  }
}

Tensor pad_index(const Tensor& x, const std::vector<int64_t>& pads, PadMode mode, double value) {
  const char* name = mode == PadMode::Reflect ? "reflect" : "replicate";
  const int64_t pairs = int64_t(pads.size() / 2);
  DM_CHECK(pairs >= 1 && pairs <= 3 && (x.dim() == pairs + 1 || x.dim() == pairs + 2), "pad", "expected ",
           name,
           " padding of the last 1, 2 or 3 dims of a 2-D/3-D, 3-D/4-D or 4-D/5-D input (2, 4 or 6 pad "
           "values), got ",
           pads.size(), " pad values for input ", x.sizes());
  DM_CHECK(value == 0.0, "pad", "expected no fill value for ", name, " padding, got ", value);
  kernels::PadGeometry geo;
  geo.maps.fill({0});
  Shape out_sizes = x.sizes();
  for (size_t i = 0; i < size_t(pairs); ++i) {
    const int64_t d = padded_dim(x, i), l = pads[2 * i], r = pads[2 * i + 1], n = x.size(d);
    DM_CHECK(n > 0, "pad", "expected non-empty padded dims for ", name, " padding, got input ", x.sizes());
    DM_CHECK(mode != PadMode::Reflect || (l < n && r < n && l > -n && r > -n), "pad",
             "expected reflect padding smaller than the input size ", n, " of dim ", d, ", got ", l, " and ",
             r);
    const int64_t m = n + l + r;
    DM_CHECK(m > 0, "pad", "expected a positive output size for dim ", d, " of input ", x.sizes(), ", got ",
             m, " from pads ", l, " and ", r);
    out_sizes[size_t(d)] = m;
    std::vector<int64_t>& map = geo.maps[2 - i];
    map.resize(size_t(m));
    for (int64_t o = 0; o < m; ++o) map[size_t(o)] = source_index(o, l, n, mode);
  }
  geo.batch_sizes.assign(x.sizes().begin(), x.sizes().end() - pairs);
  geo.left = pads[0];
  geo.in_last = x.size(-1);

  Tensor out = empty(out_sizes, x.dtype());
  set_pad_strides(geo, x.strides(), out.strides(), size_t(pairs));
  dispatch_numeric(x.dtype(), "pad", [&](auto tag) {
    using T = decltype(tag);
    kernels::pad_gather(geo, out.data<T>(), x.data<T>());
  });
  return record("pad", out, {x}, [geo, in_sizes = x.sizes(), pairs](const Tensor& g) {
    Tensor gi = zeros(in_sizes, g.dtype());
    kernels::PadGeometry bg = geo;
    set_pad_strides(bg, gi.strides(), g.strides(), size_t(pairs));
    dispatch_floating(g.dtype(), "pad_backward", [&](auto tag) {
      using T = decltype(tag);
      kernels::pad_scatter_add(bg, gi.data<T>(), g.data<T>());
    });
    return std::vector<Tensor>{gi};
  });
}

}  // namespace

Tensor pad(const Tensor& x, const std::vector<int64_t>& pads, PadMode mode, double value) {
  DM_PROFILE_OP("pad");
  DM_CHECK(pads.size() % 2 == 0, "pad", "expected an even number of pad values, got ", pads.size());
  DM_CHECK(int64_t(pads.size()) <= 2 * x.dim(), "pad", "expected at most ", 2 * x.dim(),
           " pad values for input ", x.sizes(), ", got ", pads.size());
  if (mode == PadMode::Constant) return pad_constant(x, pads, value);
  return pad_index(x, pads, mode, value);
}

}  // namespace depthmot::core
