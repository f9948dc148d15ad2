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
  test_train_crash.cpp
  test_validation.cpp
  test_fuzz_regressions.cpp
  test_real_video.cpp
  test_distributed.cpp
)
target_link_libraries(depthmot_tests PRIVATE catch_main cli bench pipeline tracker_eval train tracker core nn depth Catch2::Catch2)
target_compile_definitions(depthmot_tests PRIVATE DEPTHMOT_FIXTURE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fixtures"
                                                 DEPTHMOT_BIN_DIR="${PROJECT_BINARY_DIR}/apps")
if(MPI_CXX_FOUND)
  target_compile_definitions(depthmot_tests PRIVATE DEPTHMOT_MPIEXEC="${MPIEXEC_EXECUTABLE}")
endif()
# Some tests run the tools themselves (exit codes, --help, end-to-end golden cases).
add_dependencies(depthmot_tests depthmot-selfcheck depthmot-inspect depthmot-infer depthmot-track depthmot-eval
                 depthmot-bench depthmot-synth depthmot-train depthmot-hog depthmot-montage)
# --warn NoTests: a test whose name ctest cannot pass back to Catch (a ';' in it splits the name) fails instead
# of running nothing and passing.
catch_discover_tests(depthmot_tests EXTRA_ARGS --warn NoTests)

add_test(NAME gradcheck_coverage
         COMMAND ${CMAKE_COMMAND} -DTEST_EXE=$<TARGET_FILE:depthmot_tests> -P ${CMAKE_CURRENT_SOURCE_DIR}/gradcheck_coverage.cmake)

# No library includes a header of a layer above it (docs/architecture.md); the second test proves the check
# sees each kind of violation in a small committed tree.
add_test(NAME layering COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                               -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.cmake)
add_test(NAME layering_check_finds_violations
         COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/fixtures/layers_bad
                 -DEXPECT_VIOLATIONS=4 -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.cmake)

# ThreadSanitizer subset (preset "tsan", scripts/test_tsan.sh): the OpenMP kernels, the optimisers, the
# autograd engine and the data loader's worker threads, in a binary of its own so the TSan build stays
# small. Only defined in a thread-sanitized build; its tests carry the ctest label "tsan".
if(DEPTHMOT_SANITIZE MATCHES "thread")
  # The slowest tests first (ctest starts them in this order when it has no timings yet).
  add_executable(depthmot_tsan_tests
    test_deform_conv2d.cpp
    gradcheck_helpers.cpp
    fixtures.cpp
    test_autograd.cpp
    test_elementwise.cpp
    test_reduce.cpp
    test_softmax.cpp
    test_gemm.cpp
    test_pack.cpp
    test_conv2d.cpp
    test_conv2d_winograd.cpp
    test_conv_transpose2d.cpp
    test_batch_norm.cpp
    test_pool.cpp
    test_resize.cpp
    test_photometric.cpp
    test_optim.cpp
    test_profiler.cpp
    test_datasets.cpp
  )
  target_link_libraries(depthmot_tsan_tests PRIVATE catch_main train depth nn core Catch2::Catch2)
  target_compile_definitions(depthmot_tsan_tests PRIVATE DEPTHMOT_FIXTURE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fixtures"
                                                      DEPTHMOT_BIN_DIR="${PROJECT_BINARY_DIR}/apps")
  # Left out: the one test that runs a tool (the tools are not built here), and three that take 30 - 50 s
  # each under TSan on 2 cores: the two deform_conv2d random-shape sweeps, whose time goes to the serial
  # reference (the other deform_conv2d tests run the same parallel kernels), and the single-threaded
  # 10,000-op autograd chain.
  catch_discover_tests(depthmot_tsan_tests
                       TEST_SPEC "~*DEPTHMOT_PROFILE=FILE*" "~deform_conv2d: randomized*"
                                 "~*-op chain runs and frees without recursion"
                       TEST_PREFIX "tsan/" EXTRA_ARGS --warn NoTests PROPERTIES LABELS tsan)
  # Proves the setup sees races: "race" must be reported, "clean" must not (scripts/test_tsan.sh).
  add_executable(depthmot_tsan_selftest tsan_selftest.cpp)
  target_link_libraries(depthmot_tsan_selftest PRIVATE OpenMP::OpenMP_CXX)
endif()
