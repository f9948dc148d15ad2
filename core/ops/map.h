#pragma once
// Op-layer helpers that run an elementwise lambda over broadcast tensors and allocate the result.
// Used by the op families to write forwards and fused backwards; no autograd is recorded here.

#include <type_traits>

#include "core/check.h"
#include "core/kernels/elementwise.h"
#include "core/profiler.h"
#include "core/tensor.h"

namespace depthmot::core::detail {

enum class Types { Floating, Numeric, All };

template <Types K, class Fn>
decltype(auto) dispatch(DType dtype, const char* op, Fn&& fn) {
  if constexpr (K == Types::Floating) {
    return dispatch_floating(dtype, op, fn);
  } else if constexpr (K == Types::Numeric) {
    return dispatch_numeric(dtype, op, fn);
  } else {
    return dispatch_all(dtype, fn);
  }
}

/// Strides of `t` broadcast to `sizes` (0 on broadcast dims); `t` must be broadcastable to `sizes`.
Shape broadcast_strides(const Tensor& t, const Shape& sizes);

/// Result element type of f: uint8_t (a Bool mask) or T.
template <class R, class T>
using result_t = std::conditional_t<std::is_same_v<R, bool> || std::is_same_v<R, uint8_t>, uint8_t, T>;

/// out = f(x) elementwise; the result is T, or Bool when f returns bool.
template <Types K = Types::Floating, class F>
Tensor map1(const char* op, const Tensor& x, F f) {
  DM_PROFILE_OP(op);
  return dispatch<K>(x.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    using R = result_t<decltype(f(T{})), T>;
    Tensor out = empty(x.sizes(), dtype_of<R>());
    auto g = kernels::make_geometry<2>(x.sizes(), {out.strides(), x.strides()});
    kernels::unary_kernel(g, out.data<R>(), x.data<T>(), [&](T v) { return R(f(v)); });
    return out;
  });
}

/// out = f(a, b) with broadcasting; a and b must share a dtype.
template <Types K = Types::Floating, class F>
Tensor map2(const char* op, const Tensor& a, const Tensor& b, F f) {
  DM_PROFILE_OP(op);
  DM_CHECK(a.dtype() == b.dtype(), op, "expected tensors of one dtype, got ", dtype_name(a.dtype()), " and ",
           dtype_name(b.dtype()));
  Shape sizes = broadcast_shapes(a.sizes(), b.sizes(), op);
  return dispatch<K>(a.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    using R = result_t<decltype(f(T{}, T{})), T>;
    Tensor out = empty(sizes, dtype_of<R>());
    auto g = kernels::make_geometry<3>(
        sizes, {out.strides(), broadcast_strides(a, sizes), broadcast_strides(b, sizes)});
    kernels::binary_kernel(g, out.data<R>(), a.data<T>(), b.data<T>(), [&](T x, T y) { return R(f(x, y)); });
    return out;
  });
}

/// out = f(x) for floating x, where f is generic over the value type: float64 elements go through
/// f(double) (scalar std:: math), float32 elements through f(kernels::vec::F32) packets (see
/// kernels/vec_math.h). `cost` is the work per element relative to an add and sets the parallel threshold
/// (kernels::parallel_threshold): about 2 for exp, log and sigmoid, 4 for tanh, softplus and log_sigmoid.
template <class F>
Tensor vmap1(const char* op, const Tensor& x, F f, int64_t cost = 2) {
  DM_PROFILE_OP(op);
  return dispatch_floating(x.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    Tensor out = empty(x.sizes(), dtype_of<T>());
    auto g = kernels::make_geometry<2>(x.sizes(), {out.strides(), x.strides()});
    if constexpr (std::is_same_v<T, float>) {
      kernels::unary_vec_kernel(g, out.data<float>(), x.data<float>(), f, cost);
    } else {
      kernels::unary_kernel(g, out.data<T>(), x.data<T>(), f);
    }
    return out;
  });
}

/// out = f(a, b) with broadcasting, f generic over the value type as in vmap1; a and b share a dtype.
template <class F>
Tensor vmap2(const char* op, const Tensor& a, const Tensor& b, F f, int64_t cost = 2) {
  DM_PROFILE_OP(op);
  DM_CHECK(a.dtype() == b.dtype(), op, "expected tensors of one dtype, got ", dtype_name(a.dtype()), " and ",
           dtype_name(b.dtype()));
  Shape sizes = broadcast_shapes(a.sizes(), b.sizes(), op);
  return dispatch_floating(a.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    Tensor out = empty(sizes, dtype_of<T>());
    auto g = kernels::make_geometry<3>(
        sizes, {out.strides(), broadcast_strides(a, sizes), broadcast_strides(b, sizes)});
    if constexpr (std::is_same_v<T, float>) {
      kernels::binary_vec_kernel(g, out.data<float>(), a.data<float>(), b.data<float>(), f, cost);
    } else {
      kernels::binary_kernel(g, out.data<T>(), a.data<T>(), b.data<T>(), f);
    }
    return out;
  });
}

/// out = f(a, b, c) with broadcasting; a, b and c must share a dtype, except that `a` may be Bool.
template <Types K = Types::Floating, class F>
Tensor map3(const char* op, const Tensor& a, const Tensor& b, const Tensor& c, F f) {
  DM_PROFILE_OP(op);
  DM_CHECK(b.dtype() == c.dtype() && (a.dtype() == b.dtype() || a.dtype() == DType::Bool), op,
           "expected tensors of one dtype, got ", dtype_name(a.dtype()), ", ", dtype_name(b.dtype()), " and ",
           dtype_name(c.dtype()));
  Shape sizes = broadcast_shapes(broadcast_shapes(a.sizes(), b.sizes(), op), c.sizes(), op);
  return dispatch<K>(b.dtype(), op, [&](auto tag) {
    using T = decltype(tag);
    Tensor out = empty(sizes, dtype_of<T>());
    auto g = kernels::make_geometry<4>(sizes, {out.strides(), broadcast_strides(a, sizes),
                                               broadcast_strides(b, sizes), broadcast_strides(c, sizes)});
    auto run = [&](auto atag) {
      using A = decltype(atag);
      kernels::ternary_kernel(g, out.data<T>(), a.data<A>(), b.data<T>(), c.data<T>(),
                              [&](A x, T y, T z) { return T(f(x, y, z)); });
    };
    if (a.dtype() == DType::Bool) {
      run(uint8_t{});
    } else {
      run(T{});
    }
    return out;
  });
}

}  // namespace depthmot::core::detail
