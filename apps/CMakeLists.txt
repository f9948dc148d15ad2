add_subdirectory(pipeline)
add_subdirectory(bench)

# Process set-up shared by the batch tools.
add_library(apps_base STATIC heap.cpp)
target_include_directories(apps_base PUBLIC ${PROJECT_SOURCE_DIR})

add_executable(depthmot-selfcheck selfcheck_main.cpp)
target_link_libraries(depthmot-selfcheck PRIVATE core)

add_executable(depthmot-inspect inspect_main.cpp)
target_link_libraries(depthmot-inspect PRIVATE depth)

add_executable(depthmot-infer infer_main.cpp)
target_link_libraries(depthmot-infer PRIVATE pipeline)

add_executable(depthmot-track track_main.cpp)
target_link_libraries(depthmot-track PRIVATE pipeline)

add_executable(depthmot-eval eval_main.cpp)
target_link_libraries(depthmot-eval PRIVATE tracker_eval apps_base core)

add_executable(depthmot-bench bench_main.cpp)
target_link_libraries(depthmot-bench PRIVATE bench)

add_executable(depthmot-synth synth_main.cpp)
target_link_libraries(depthmot-synth PRIVATE train)
