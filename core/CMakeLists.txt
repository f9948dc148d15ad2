add_library(core STATIC
  shape.cpp
  storage.cpp
  random.cpp
  tensor.cpp
  autograd/node.cpp
  autograd/engine.cpp
  autograd/gradcheck.cpp
  ops/elementwise.cpp
  ops/activation.cpp
  ops/reduce.cpp
  kernels/gemm.cpp
  ops/linalg.cpp
  ops/softmax.cpp
  ops/shape_ops.cpp
  ops/index.cpp
  ops/conv.cpp
  ops/conv_transpose.cpp
  ops/deform_conv.cpp
  ops/norm.cpp
  ops/pool.cpp
  ops/resize.cpp
  kernels/sgemm.cpp
  kernels/conv2d.cpp
  kernels/conv2d_ref.cpp
  kernels/conv2d_cv.cpp
  kernels/conv2d_cv_bwdw.cpp
  kernels/conv_transpose2d.cpp
  kernels/deform_conv2d.cpp
  kernels/batch_norm.cpp
  kernels/pool2d.cpp
  kernels/upsample.cpp
  kernels/grid_sample.cpp
  io/safetensors.cpp
  io/pth.cpp
)
target_include_directories(core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(core PUBLIC OpenMP::OpenMP_CXX Eigen3::Eigen)
