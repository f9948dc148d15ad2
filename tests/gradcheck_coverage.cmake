# Fails when a differentiable op named in the core engine, kernels or losses issue lacks its "gradcheck: <op>" test.
# Usage: cmake -DTEST_EXE=path/to/depthmot_tests -P gradcheck_coverage.cmake
set(required
  add sub mul div neg pow exp log sqrt rsqrt abs clamp sigmoid tanh relu elu log_sigmoid softplus
  minimum maximum where sum mean max min amax amin matmul mm bmm linear cat stack split chunk pad
  gather index_select scatter_add softmax log_softmax nll_loss cross_entropy
  view reshape flatten permute transpose slice narrow select expand unsqueeze squeeze contiguous clone to
  conv2d conv2d_relu conv_transpose2d deform_conv2d deform_conv2d_relu batch_norm2d batch_norm2d_act add_relu max_pool2d avg_pool2d upsample_nearest2d upsample_bilinear2d
  grid_sample photometric_error
  focal reg_l1 id_ce ssim photometric backproject reproject transform_from_axis_angle project smoothness uncertainty)
execute_process(COMMAND ${TEST_EXE} --list-test-names-only "[gradcheck]" OUTPUT_VARIABLE listed RESULT_VARIABLE rc)
if(NOT rc EQUAL 0 AND NOT rc GREATER 0)
  message(FATAL_ERROR "could not list tests of ${TEST_EXE}")
endif()
string(REPLACE "\n" ";" names "${listed}")
set(missing "")
foreach(op IN LISTS required)
  list(FIND names "gradcheck: ${op}" found)
  if(found EQUAL -1)
    list(APPEND missing ${op})
  endif()
endforeach()
if(missing)
  message(FATAL_ERROR "ops without a [gradcheck] test: ${missing}")
endif()
list(LENGTH required n)
message(STATUS "all ${n} differentiable ops have a gradcheck test")
