# depthmot-bench's subcommands: the layers, kernels, whole networks, tracker and training loader, timed.
add_library(bench STATIC layers.cpp ops.cpp model.cpp train_step.cpp tracker.cpp loader.cpp allreduce.cpp)
target_include_directories(bench PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(bench PUBLIC cli train depth nn tracker core)
