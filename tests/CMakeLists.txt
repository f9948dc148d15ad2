find_package(Catch2 2 REQUIRED)
include(Catch)

add_library(catch_main OBJECT catch_main.cpp)
target_link_libraries(catch_main PUBLIC Catch2::Catch2)

add_executable(depthmot_tests
  gradcheck_helpers.cpp
  test_tensor.cpp
  test_autograd.cpp
  test_elementwise.cpp
  test_reduce.cpp
  test_views.cpp
  test_training.cpp
  test_optim.cpp
  test_linalg.cpp
  test_softmax.cpp
  test_shape_ops.cpp
  test_index.cpp
  fixtures.cpp
  test_safetensors.cpp
  test_atomic_file.cpp
  test_gemm.cpp
  test_pack.cpp
  test_conv2d.cpp
  test_conv2d_winograd.cpp
  test_conv_transpose2d.cpp
  test_deform_conv2d.cpp
  test_batch_norm.cpp
  test_profiler.cpp
  test_fused.cpp
  test_pool.cpp
  test_resize.cpp
  test_photometric.cpp
  test_pth.cpp
  test_nn_module.cpp
  test_nn_layers.cpp
  test_networks.cpp
  test_models.cpp
  test_apps.cpp
  test_det_losses.cpp
  test_depth_losses.cpp
  test_objective.cpp
  test_tracker_blocks.cpp
  test_byte_tracker.cpp
  test_tracker_golden.cpp
  test_depth_tracker.cpp
  test_sort_tracker.cpp
  test_gmc.cpp
  test_track_io.cpp
  test_decode.cpp
  test_track_app.cpp
  test_bench_cli.cpp
  test_eval_metrics.cpp
  test_eval_io.cpp
  test_eval_protocol_golden.cpp
  test_synth.cpp
  test_datasets.cpp
  test_jde_dataset.cpp
  test_depth_metrics.cpp
  test_synth_dataset.cpp
  test_cli.cpp
  test_tools.cpp
  test_train_checkpoint.cpp
  test_run_log.cpp
  test_trainer.cpp
  test_validation.cpp
  test_fuzz_regressions.cpp
)
target_link_libraries(depthmot_tests PRIVATE catch_main cli bench pipeline tracker_eval train tracker core nn depth Catch2::Catch2)
target_compile_definitions(depthmot_tests PRIVATE DEPTHMOT_FIXTURE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fixtures"
                                                 DEPTHMOT_BIN_DIR="${PROJECT_BINARY_DIR}/apps")
# Some tests run the tools themselves (exit codes, --help, end-to-end golden cases).
add_dependencies(depthmot_tests depthmot-selfcheck depthmot-inspect depthmot-infer depthmot-track depthmot-eval
                 depthmot-bench depthmot-synth depthmot-train)
catch_discover_tests(depthmot_tests)

add_test(NAME gradcheck_coverage
         COMMAND ${CMAKE_COMMAND} -DTEST_EXE=$<TARGET_FILE:depthmot_tests> -P ${CMAKE_CURRENT_SOURCE_DIR}/gradcheck_coverage.cmake)

# No library includes a header of a layer above it (docs/architecture.md); the second test proves the check
# sees each kind of violation in a small committed tree.
add_test(NAME layering COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                               -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.cmake)
add_test(NAME layering_check_finds_violations
         COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/fixtures/layers_bad
                 -DEXPECT_VIOLATIONS=4 -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.cmake)
