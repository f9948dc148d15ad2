add_subdirectory(cli)
add_subdirectory(pipeline)
add_subdirectory(bench)

# One thin main per binary: declare its options (apps/cli), call a library.
add_executable(depthmot-selfcheck selfcheck_main.cpp)
target_link_libraries(depthmot-selfcheck PRIVATE cli core)

add_executable(depthmot-inspect inspect_main.cpp)
target_link_libraries(depthmot-inspect PRIVATE cli depth)

add_executable(depthmot-infer infer_main.cpp)
target_link_libraries(depthmot-infer PRIVATE cli pipeline)

add_executable(depthmot-track track_main.cpp)
target_link_libraries(depthmot-track PRIVATE cli pipeline)

add_executable(depthmot-hog hog_main.cpp)
target_link_libraries(depthmot-hog PRIVATE cli pipeline)

add_executable(depthmot-montage montage_main.cpp)
target_link_libraries(depthmot-montage PRIVATE cli pipeline)

add_executable(depthmot-eval eval_main.cpp)
target_link_libraries(depthmot-eval PRIVATE cli tracker_eval core)

add_executable(depthmot-bench bench_main.cpp)
target_link_libraries(depthmot-bench PRIVATE cli bench)

add_executable(depthmot-synth synth_main.cpp)
target_link_libraries(depthmot-synth PRIVATE cli train)

add_executable(depthmot-train train_main.cpp)
target_link_libraries(depthmot-train PRIVATE cli pipeline train)
