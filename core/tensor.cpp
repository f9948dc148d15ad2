#include "core/tensor.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <ostream>

#include "core/autograd/engine.h"
#include "core/autograd/grad_mode.h"
#include "core/autograd/node.h"
#include "core/check.h"
#include "core/kernels/loops.h"
#include "core/ops/reduce.h"
#include "core/profiler.h"
#include "core/random.h"

namespace depthmot::core {
namespace {

Tensor make_tensor(std::shared_ptr<Storage> storage, Shape sizes, Shape strides, int64_t offset,
                   DType dtype) {
  auto impl = std::make_shared<TensorImpl>();
  impl->storage = std::move(storage);
  impl->sizes = std::move(sizes);
  impl->strides = std::move(strides);
  impl->offset = offset;
  impl->dtype = dtype;
  return Tensor(std::move(impl));
}

Tensor make_view(const Tensor& base, Shape sizes, Shape strides, int64_t offset) {
  return make_tensor(base.storage(), std::move(sizes), std::move(strides), offset, base.dtype());
}

// PyTorch's view stride rule: the new shape must split/merge only dims that are contiguous to each other.
std::optional<Shape> view_strides(const Shape& old_sizes, const Shape& old_strides, const Shape& new_sizes) {
  if (old_sizes.empty()) return contiguous_strides(new_sizes);
  if (shape_numel(old_sizes) == 0) return contiguous_strides(new_sizes);
  Shape new_strides(new_sizes.size());
  int64_t view_d = int64_t(new_sizes.size()) - 1;
  int64_t chunk_base_stride = old_strides.back();
  int64_t tensor_numel = 1, view_numel = 1;
  for (int64_t d = int64_t(old_sizes.size()) - 1; d >= 0; --d) {
    tensor_numel *= old_sizes[d];
    if (d == 0 || (old_sizes[d - 1] != 1 && old_strides[d - 1] != tensor_numel * chunk_base_stride)) {
      while (view_d >= 0 && (view_numel < tensor_numel || new_sizes[view_d] == 1)) {
        new_strides[view_d] = view_numel * chunk_base_stride;
        view_numel *= new_sizes[view_d];
        --view_d;
      }
      if (view_numel != tensor_numel) return std::nullopt;
      if (d > 0) {
        chunk_base_stride = old_strides[d - 1];
        tensor_numel = 1;
        view_numel = 1;
      }
    }
  }
  if (view_d != -1) return std::nullopt;
  return new_strides;
}

Shape infer_size(const Shape& sizes, int64_t numel, const char* op, const Shape& from) {
  Shape out = sizes;
  int64_t known = 1, infer = -1;
  for (size_t i = 0; i < out.size(); ++i) {
    if (out[i] == -1) {
      DM_CHECK(infer < 0, op, "expected at most one -1 in the shape, got ", sizes);
      infer = int64_t(i);
    } else {
      DM_CHECK(out[i] >= 0, op, "expected non-negative sizes, got ", sizes);
      known *= out[i];
    }
  }
  if (infer >= 0) {
    DM_CHECK(known != 0 && numel % known == 0, op, "expected a shape compatible with ", from, ", got ",
             sizes);
    out[infer] = numel / known;
  }
  DM_CHECK(shape_numel(out) == numel, op, "expected a shape with ", numel, " elements (input ", from,
           "), got ", sizes);
  return out;
}

int64_t element_offset(const Tensor& t, std::initializer_list<int64_t> index) {
  DM_CHECK(int64_t(index.size()) == t.dim(), "at", "expected ", t.dim(), " indices for shape ", t.sizes(),
           ", got ", index.size());
  int64_t off = t.offset(), d = 0;
  for (int64_t i : index) {
    DM_CHECK(i >= 0 && i < t.size(d), "at", "expected index ", i, " of dim ", d, " within shape ", t.sizes(),
             ", got it out of range");
    off += i * t.stride(d++);
  }
  return off;
}

template <class T>
double read_as_double(const void* base, int64_t off) {
  return double(static_cast<const T*>(base)[off]);
}

// Whether the memory spans of two views of one storage intersect.
bool overlaps(const Tensor& a, const Tensor& b) {
  if (a.storage() != b.storage() || a.numel() == 0 || b.numel() == 0) return false;
  auto span = [](const Tensor& t) {
    int64_t hi = t.offset();
    for (int64_t d = 0; d < t.dim(); ++d) hi += (t.size(d) - 1) * t.stride(d);
    return std::pair<int64_t, int64_t>{t.offset(), hi};
  };
  auto [a0, a1] = span(a);
  auto [b0, b1] = span(b);
  return a0 <= b1 && b0 <= a1;
}

void check_inplace(const Tensor& t, const char* op) {
  DM_CHECK(
      !(t.requires_grad() && grad_mode_enabled()), op,
      "expected a tensor that does not require grad (or a NoGradGuard scope) for an in-place update, got one "
      "that requires grad");
}

}  // namespace

int64_t Tensor::size(int64_t dim_) const {
  return impl_->sizes[wrap_dim(dim_, dim(), "size")];
}
int64_t Tensor::stride(int64_t dim_) const {
  return impl_->strides[wrap_dim(dim_, dim(), "stride")];
}

bool Tensor::is_contiguous() const {
  if (numel() == 0) return true;
  int64_t expected = 1;
  for (int64_t d = dim() - 1; d >= 0; --d) {
    if (impl_->sizes[d] == 1) continue;
    if (impl_->strides[d] != expected) return false;
    expected *= impl_->sizes[d];
  }
  return true;
}

void* Tensor::raw_data() const {
  return static_cast<char*>(impl_->storage->data()) + impl_->offset * int64_t(dtype_size(impl_->dtype));
}

template <class T>
T* Tensor::data() const {
  DM_CHECK(dtype() == dtype_of<T>(), "data", "expected a ", dtype_name(dtype_of<T>()), " tensor, got ",
           dtype_name(dtype()));
  return static_cast<T*>(raw_data());
}

double Tensor::at(std::initializer_list<int64_t> index) const {
  int64_t off = element_offset(*this, index);
  return dispatch_all(dtype(),
                      [&](auto tag) { return read_as_double<decltype(tag)>(storage()->data(), off); });
}

void Tensor::set(std::initializer_list<int64_t> index, double value) const {
  int64_t off = element_offset(*this, index);
  storage()->bump_version();
  dispatch_all(dtype(), [&](auto tag) {
    using T = decltype(tag);
    static_cast<T*>(storage()->data())[off] = T(value);
  });
}

double Tensor::item() const {
  DM_CHECK(numel() == 1, "item", "expected a tensor with one element, got shape ", sizes());
  return dispatch_all(dtype(), [&](auto tag) { return read_as_double<decltype(tag)>(raw_data(), 0); });
}

template <class T>
std::vector<T> Tensor::to_vector() const {
  Tensor c = contiguous();
  std::vector<T> out(size_t(c.numel()));
  dispatch_all(c.dtype(), [&](auto tag) {
    using S = decltype(tag);
    const S* p = static_cast<const S*>(c.raw_data());
    for (size_t i = 0; i < out.size(); ++i) out[i] = T(p[i]);
  });
  return out;
}

// ---- views -------------------------------------------------------------------------------------------

Tensor Tensor::view(const Shape& new_sizes) const {
  Shape sizes_out = infer_size(new_sizes, numel(), "view", sizes());
  auto strides_out = view_strides(sizes(), strides(), sizes_out);
  DM_CHECK(strides_out.has_value(), "view",
           "expected a shape compatible with the input's strides (use reshape), got ", sizes_out,
           " for input ", sizes(), " with strides ", strides());
  Tensor out = make_view(*this, sizes_out, *strides_out, offset());
  Shape in_sizes = sizes();
  return record("view", out, {*this},
                [in_sizes](const Tensor& g) { return std::vector<Tensor>{g.reshape(in_sizes)}; });
}

Tensor Tensor::reshape(const Shape& new_sizes) const {
  Shape sizes_out = infer_size(new_sizes, numel(), "reshape", sizes());
  if (view_strides(sizes(), strides(), sizes_out)) return view(sizes_out);
  return contiguous().view(sizes_out);
}

Tensor Tensor::flatten(int64_t start_dim, int64_t end_dim) const {
  if (dim() == 0) return reshape({1});
  int64_t s = wrap_dim(start_dim, dim(), "flatten"), e = wrap_dim(end_dim, dim(), "flatten");
  DM_CHECK(s <= e, "flatten", "expected start_dim <= end_dim, got ", start_dim, " and ", end_dim);
  Shape out(sizes().begin(), sizes().begin() + s);
  int64_t n = 1;
  for (int64_t d = s; d <= e; ++d) n *= size(d);
  out.push_back(n);
  out.insert(out.end(), sizes().begin() + e + 1, sizes().end());
  return reshape(out);
}

Tensor Tensor::permute(const std::vector<int64_t>& dims) const {
  DM_CHECK(int64_t(dims.size()) == dim(), "permute", "expected ", dim(), " dims for input ", sizes(),
           ", got ", Shape(dims));
  Shape sz(dims.size()), st(dims.size());
  std::vector<int64_t> inverse(dims.size(), -1);
  for (size_t i = 0; i < dims.size(); ++i) {
    int64_t d = wrap_dim(dims[i], dim(), "permute");
    DM_CHECK(inverse[d] < 0, "permute", "expected each dim once, got ", Shape(dims));
    inverse[d] = int64_t(i);
    sz[i] = size(d);
    st[i] = stride(d);
  }
  Tensor out = make_view(*this, sz, st, offset());
  return record("permute", out, {*this},
                [inverse](const Tensor& g) { return std::vector<Tensor>{g.permute(inverse)}; });
}

Tensor Tensor::transpose(int64_t dim0, int64_t dim1) const {
  if (dim() == 0) return *this;
  std::vector<int64_t> dims(static_cast<size_t>(dim()));
  for (int64_t i = 0; i < dim(); ++i) dims[i] = i;
  std::swap(dims[wrap_dim(dim0, dim(), "transpose")], dims[wrap_dim(dim1, dim(), "transpose")]);
  return permute(dims);
}

Tensor Tensor::t() const {
  DM_CHECK(dim() <= 2, "t", "expected a tensor with at most 2 dims, got ", sizes());
  return dim() < 2 ? *this : transpose(0, 1);
}

Tensor Tensor::slice(int64_t dim_, int64_t start, int64_t end, int64_t step) const {
  int64_t d = wrap_dim(dim_, dim(), "slice");
  DM_CHECK(step > 0, "slice", "expected a positive step, got ", step);
  int64_t n = size(d);
  if (start < 0) start += n;
  if (end < 0) end += n;
  start = std::clamp<int64_t>(start, 0, n);
  end = std::clamp<int64_t>(end, start, n);
  Shape sz = sizes(), st = strides();
  sz[d] = (end - start + step - 1) / step;
  st[d] = stride(d) * step;
  Tensor out = make_view(*this, sz, st, offset() + start * stride(d));
  Shape in_sizes = sizes();
  return record("slice", out, {*this}, [in_sizes, d, start, end, step](const Tensor& g) {
    Tensor z = zeros(in_sizes, g.dtype());
    z.slice(d, start, end, step).copy_(g);
    return std::vector<Tensor>{z};
  });
}

Tensor Tensor::narrow(int64_t dim_, int64_t start, int64_t length) const {
  int64_t d = wrap_dim(dim_, dim(), "narrow");
  DM_CHECK(start >= 0 && length >= 0 && start + length <= size(d), "narrow",
           "expected start + length <= ", size(d), " for dim ", d, " of input ", sizes(), ", got start ",
           start, " and length ", length);
  return slice(d, start, start + length);
}

Tensor Tensor::select(int64_t dim_, int64_t index) const {
  int64_t d = wrap_dim(dim_, dim(), "select");
  int64_t n = size(d);
  DM_CHECK(index >= -n && index < n, "select", "expected index in [", -n, ", ", n, ") for dim ", d,
           " of input ", sizes(), ", got ", index);
  if (index < 0) index += n;
  Shape sz = sizes(), st = strides();
  sz.erase(sz.begin() + d);
  st.erase(st.begin() + d);
  Tensor out = make_view(*this, sz, st, offset() + index * stride(d));
  Shape in_sizes = sizes();
  return record("select", out, {*this}, [in_sizes, d, index](const Tensor& g) {
    Tensor z = zeros(in_sizes, g.dtype());
    z.select(d, index).copy_(g);
    return std::vector<Tensor>{z};
  });
}

Tensor Tensor::expand(const Shape& new_sizes) const {
  DM_CHECK(int64_t(new_sizes.size()) >= dim(), "expand", "expected at least ", dim(), " dims, got ",
           new_sizes, " for input ", sizes());
  size_t lead = new_sizes.size() - size_t(dim());
  Shape sz(new_sizes.size()), st(new_sizes.size());
  for (size_t i = 0; i < new_sizes.size(); ++i) {
    if (i < lead) {
      DM_CHECK(new_sizes[i] >= 0, "expand", "expected non-negative new leading sizes, got ", new_sizes);
      sz[i] = new_sizes[i];
      st[i] = 0;
      continue;
    }
    int64_t cur = size(int64_t(i - lead)), want = new_sizes[i] == -1 ? cur : new_sizes[i];
    DM_CHECK(cur == want || cur == 1, "expand", "expected a shape the input ", sizes(),
             " broadcasts to, got ", new_sizes);
    sz[i] = want;
    st[i] = cur == want ? stride(int64_t(i - lead)) : 0;
  }
  Tensor out = make_view(*this, sz, st, offset());
  Shape in_sizes = sizes();
  return record("expand", out, {*this},
                [in_sizes](const Tensor& g) { return std::vector<Tensor>{sum_to(g, in_sizes)}; });
}

Tensor Tensor::unsqueeze(int64_t dim_) const {
  int64_t d = wrap_dim(dim_, dim() + 1, "unsqueeze");
  Shape sz = sizes();
  sz.insert(sz.begin() + d, 1);
  return view(sz);
}

Tensor Tensor::squeeze() const {
  Shape sz;
  for (int64_t s : sizes())
    if (s != 1) sz.push_back(s);
  return view(sz);
}

Tensor Tensor::squeeze(int64_t dim_) const {
  int64_t d = wrap_dim(dim_, dim(), "squeeze");
  if (size(d) != 1) return *this;
  Shape sz = sizes();
  sz.erase(sz.begin() + d);
  return view(sz);
}

Tensor Tensor::contiguous() const {
  if (is_contiguous()) return *this;
  return clone();
}

Tensor Tensor::clone() const {
  DM_PROFILE_OP("clone");
  Tensor out = empty(sizes(), dtype());
  {
    NoGradGuard guard;
    out.copy_(*this);
  }
  return record("clone", out, {*this}, [](const Tensor& g) { return std::vector<Tensor>{g}; });
}

Tensor Tensor::to(DType target) const {
  if (target == dtype()) return *this;
  DM_PROFILE_OP("to");
  Tensor out = empty(sizes(), target);
  {
    NoGradGuard guard;
    out.copy_(*this);
  }
  if (!is_floating(target) || !is_floating(dtype())) return out;
  DType source = dtype();
  return record("to", out, {*this}, [source](const Tensor& g) { return std::vector<Tensor>{g.to(source)}; });
}

// ---- autograd ----------------------------------------------------------------------------------------

Tensor& Tensor::set_requires_grad(bool requires_grad) {
  DM_CHECK(is_leaf(), "set_requires_grad", "expected a leaf tensor, got the output of ",
           impl_->grad_fn->name(), " (use detach())");
  DM_CHECK(!requires_grad || is_floating(dtype()), "set_requires_grad", "expected a floating tensor, got ",
           dtype_name(dtype()));
  impl_->requires_grad = requires_grad;
  return *this;
}

void Tensor::set_grad(const Tensor& grad) const {
  if (!grad.defined()) {
    impl_->grad.reset();
    return;
  }
  DM_CHECK(grad.sizes() == sizes() && grad.dtype() == dtype(), "set_grad", "expected a gradient of shape ",
           sizes(), " and dtype ", dtype_name(dtype()), ", got ", grad.sizes(), " and ",
           dtype_name(grad.dtype()));
  impl_->grad = grad.impl_ptr();
}

void Tensor::register_post_accumulate_grad_hook(std::function<void(const Tensor&)> hook) const {
  DM_CHECK(is_leaf() && requires_grad(), "register_post_accumulate_grad_hook",
           "expected a leaf that requires grad, got ", is_leaf() ? "a leaf without" : "a non-leaf");
  impl_->post_accumulate_grad_hooks.push_back(std::move(hook));
}

Tensor Tensor::detach() const {
  return make_view(*this, sizes(), strides(), offset());
}

void Tensor::backward(const Tensor& grad, bool retain_graph) const {
  DM_CHECK(requires_grad(), "backward", "expected a tensor that requires grad, got one that does not");
  Tensor g = grad;
  if (!g.defined()) {
    DM_CHECK(numel() == 1, "backward",
             "expected an explicit gradient for a non-scalar output, got none for shape ", sizes());
    g = ones(sizes(), dtype());
  }
  run_backward({*this}, {g}, retain_graph);
}

// ---- in-place ------------------------------------------------------------------------------------------

const Tensor& Tensor::fill_(double value) const {
  DM_PROFILE_OP("fill_");
  check_inplace(*this, "fill_");
  storage()->bump_version();
  auto g = kernels::make_geometry<1>(sizes(), {strides()});
  dispatch_all(dtype(), [&](auto tag) {
    using T = decltype(tag);
    T* p = static_cast<T*>(storage()->data()) + offset();
    T v = T(value);
    kernels::for_each_row(
        g, [&](const std::array<int64_t, 1>& off, int64_t n, const std::array<int64_t, 1>& st) {
          T* q = p + off[0];
          for (int64_t i = 0; i < n; ++i) q[i * st[0]] = v;
        });
  });
  return *this;
}

const Tensor& Tensor::copy_(const Tensor& src) const {
  DM_PROFILE_OP("copy_");
  check_inplace(*this, "copy_");
  DM_CHECK(broadcast_shapes(src.sizes(), sizes(), "copy_") == sizes(), "copy_",
           "expected a source that broadcasts to ", sizes(), ", got ", src.sizes());
  Tensor s = src.detach().expand(sizes());
  if (overlaps(s, *this) && !(s.offset() == offset() && s.strides() == strides())) s = s.clone();
  storage()->bump_version();
  auto g = kernels::make_geometry<2>(sizes(), {strides(), s.strides()});
  dispatch_all(dtype(), [&](auto dtag) {
    using D = decltype(dtag);
    dispatch_all(s.dtype(), [&](auto stag) {
      using S = decltype(stag);
      D* d = static_cast<D*>(storage()->data()) + offset();
      const S* p = static_cast<const S*>(s.storage()->data()) + s.offset();
      kernels::for_each_row(
          g, [&](const std::array<int64_t, 2>& off, int64_t n, const std::array<int64_t, 2>& st) {
            D* q = d + off[0];
            const S* r = p + off[1];
            if (st[0] == 1 && st[1] == 1) {
              for (int64_t i = 0; i < n; ++i) q[i] = D(r[i]);
            } else {
              for (int64_t i = 0; i < n; ++i) q[i * st[0]] = D(r[i * st[1]]);
            }
          });
    });
  });
  return *this;
}

const Tensor& Tensor::add_(const Tensor& other, double alpha) const {
  DM_PROFILE_OP("add_");
  check_inplace(*this, "add_");
  storage()->bump_version();
  DM_CHECK(other.dtype() == dtype(), "add_", "expected matching dtypes, got ", dtype_name(dtype()), " and ",
           dtype_name(other.dtype()));
  DM_CHECK(broadcast_shapes(other.sizes(), sizes(), "add_") == sizes(), "add_",
           "expected an operand that broadcasts to ", sizes(), ", got ", other.sizes());
  Tensor o = other.detach().expand(sizes());
  if (overlaps(o, *this) && !(o.offset() == offset() && o.strides() == strides())) o = o.clone();
  auto g = kernels::make_geometry<2>(sizes(), {strides(), o.strides()});
  dispatch_numeric(dtype(), "add_", [&](auto tag) {
    using T = decltype(tag);
    T* d = static_cast<T*>(storage()->data()) + offset();
    const T* p = static_cast<const T*>(o.storage()->data()) + o.offset();
    T a = T(alpha);
    kernels::for_each_row(
        g, [&](const std::array<int64_t, 2>& off, int64_t n, const std::array<int64_t, 2>& st) {
          T* q = d + off[0];
          const T* r = p + off[1];
          for (int64_t i = 0; i < n; ++i) q[i * st[0]] += a * r[i * st[1]];
        });
  });
  return *this;
}

const Tensor& Tensor::mul_(double value) const {
  DM_PROFILE_OP("mul_");
  check_inplace(*this, "mul_");
  storage()->bump_version();
  auto g = kernels::make_geometry<1>(sizes(), {strides()});
  dispatch_numeric(dtype(), "mul_", [&](auto tag) {
    using T = decltype(tag);
    T* p = static_cast<T*>(storage()->data()) + offset();
    T v = T(value);
    kernels::for_each_row(
        g, [&](const std::array<int64_t, 1>& off, int64_t n, const std::array<int64_t, 1>& st) {
          T* q = p + off[0];
          for (int64_t i = 0; i < n; ++i) q[i * st[0]] *= v;
        });
  });
  return *this;
}

std::ostream& operator<<(std::ostream& os, const Tensor& t) {
  if (!t.defined()) return os << "Tensor(undefined)";
  os << "Tensor(" << dtype_name(t.dtype()) << ", " << shape_str(t.sizes()) << ")";
  if (t.numel() <= 64) {
    auto v = t.to_vector<double>();
    os << " [";
    for (size_t i = 0; i < v.size(); ++i) os << (i ? ", " : "") << v[i];
    os << "]";
  }
  return os;
}

// ---- creation ----------------------------------------------------------------------------------------

Tensor empty(const Shape& sizes, DType dtype) {
  for (int64_t s : sizes) DM_CHECK(s >= 0, "empty", "expected non-negative sizes, got ", sizes);
  auto storage = std::make_shared<Storage>(size_t(shape_numel(sizes)) * dtype_size(dtype));
  return make_tensor(std::move(storage), sizes, contiguous_strides(sizes), 0, dtype);
}

Tensor zeros(const Shape& sizes, DType dtype) {
  return empty(sizes, dtype).fill_(0.0);
}
Tensor ones(const Shape& sizes, DType dtype) {
  return empty(sizes, dtype).fill_(1.0);
}
Tensor full(const Shape& sizes, double value, DType dtype) {
  return empty(sizes, dtype).fill_(value);
}
Tensor scalar_tensor(double value, DType dtype) {
  return full({}, value, dtype);
}
Tensor empty_like(const Tensor& t) {
  return empty(t.sizes(), t.dtype());
}
Tensor zeros_like(const Tensor& t) {
  return zeros(t.sizes(), t.dtype());
}
Tensor ones_like(const Tensor& t) {
  return ones(t.sizes(), t.dtype());
}
Tensor full_like(const Tensor& t, double value) {
  return full(t.sizes(), value, t.dtype());
}

Tensor arange(double start, double end, double step, DType dtype) {
  DM_CHECK(step != 0 && std::isfinite(start) && std::isfinite(end), "arange",
           "expected finite bounds and a non-zero step, got start ", start, ", end ", end, ", step ", step);
  int64_t n = std::max<int64_t>(0, int64_t(std::ceil((end - start) / step)));
  Tensor out = empty({n}, dtype);
  dispatch_numeric(dtype, "arange", [&](auto tag) {
    using T = decltype(tag);
    T* p = out.data<T>();
    for (int64_t i = 0; i < n; ++i) p[i] = T(start + double(i) * step);
  });
  return out;
}

Tensor arange(int64_t end, DType dtype) {
  return arange(0.0, double(end), 1.0, dtype);
}

template <class T>
Tensor from_vector(const std::vector<T>& values, Shape sizes) {
  if (sizes.empty()) sizes = {int64_t(values.size())};
  DM_CHECK(shape_numel(sizes) == int64_t(values.size()), "from_vector", "expected ", shape_numel(sizes),
           " values for shape ", sizes, ", got ", values.size());
  Tensor out = empty(sizes, dtype_of<T>());
  std::copy(values.begin(), values.end(), out.data<T>());
  return out;
}

Tensor from_blob(void* data, const Shape& sizes, const Shape& strides, DType dtype,
                 std::function<void(void*)> deleter) {
  DM_CHECK(sizes.size() == strides.size(), "from_blob", "expected one stride per dim, got sizes ", sizes,
           " and strides ", strides);
  int64_t extent = 1;
  for (size_t i = 0; i < sizes.size(); ++i) {
    DM_CHECK(sizes[i] >= 0 && strides[i] >= 0, "from_blob", "expected non-negative sizes and strides, got ",
             sizes, " and ", strides);
    if (sizes[i] == 0) extent = 0;
    if (extent) extent += (sizes[i] - 1) * strides[i];
  }
  auto storage = std::make_shared<Storage>(data, size_t(extent) * dtype_size(dtype), std::move(deleter));
  return make_tensor(std::move(storage), sizes, strides, 0, dtype);
}

Tensor from_blob(void* data, const Shape& sizes, DType dtype, std::function<void(void*)> deleter) {
  return from_blob(data, sizes, contiguous_strides(sizes), dtype, std::move(deleter));
}

namespace {
template <class Sample>
Tensor random_tensor(const Shape& sizes, DType dtype, const char* op, Sample&& sample) {
  Tensor out = empty(sizes, dtype);
  dispatch_floating(dtype, op, [&](auto tag) {
    using T = decltype(tag);
    T* p = out.data<T>();
    for (int64_t i = 0; i < out.numel(); ++i) p[i] = T(sample());
  });
  return out;
}
}  // namespace

Tensor rand(const Shape& sizes, DType dtype, Generator* gen) {
  Generator& g = gen ? *gen : default_generator();
  return random_tensor(sizes, dtype, "rand", [&] { return g.uniform(); });
}

Tensor randn(const Shape& sizes, DType dtype, Generator* gen) {
  Generator& g = gen ? *gen : default_generator();
  return random_tensor(sizes, dtype, "randn", [&] { return g.normal(); });
}

Tensor randint(int64_t low, int64_t high, const Shape& sizes, Generator* gen) {
  DM_CHECK(low < high, "randint", "expected low < high, got ", low, " and ", high);
  Generator& g = gen ? *gen : default_generator();
  Tensor out = empty(sizes, DType::Int64);
  int64_t* p = out.data<int64_t>();
  for (int64_t i = 0; i < out.numel(); ++i) p[i] = g.integer(low, high);
  return out;
}

#define DM_INSTANTIATE(T)                               \
  template T* Tensor::data<T>() const;                  \
  template std::vector<T> Tensor::to_vector<T>() const; \
  template Tensor from_vector<T>(const std::vector<T>&, Shape);
DM_INSTANTIATE(float)
DM_INSTANTIATE(double)
DM_INSTANTIATE(int64_t)
DM_INSTANTIATE(uint8_t)
#undef DM_INSTANTIATE

}  // namespace depthmot::core
