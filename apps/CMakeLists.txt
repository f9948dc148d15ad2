add_subdirectory(cli)

add_executable(depthmot-selfcheck selfcheck_main.cpp)
target_link_libraries(depthmot-selfcheck PRIVATE core)



# What every binary shares without OpenCV (depthmot-eval links only this and tracker_eval).
add_library(apps_base STATIC files.cpp progress.cpp text.cpp seqinfo.cpp heap.cpp)
target_include_directories(apps_base PUBLIC ${PROJECT_SOURCE_DIR})

add_library(apps_common STATIC models.cpp preprocess.cpp decode.cpp track_io.cpp render.cpp gmc.cpp
  track_pipeline.cpp synth_io.cpp camera_truth.cpp)
target_include_directories(apps_common PUBLIC ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(apps_common PUBLIC apps_base train depth nn tracker core ${OpenCV_LIBS})

add_executable(depthmot-inspect inspect_main.cpp)
target_link_libraries(depthmot-inspect PRIVATE apps_common)

add_executable(depthmot-infer infer_main.cpp)
target_link_libraries(depthmot-infer PRIVATE apps_common)

add_executable(depthmot-track track_main.cpp)
target_link_libraries(depthmot-track PRIVATE apps_common)

add_library(eval_common STATIC eval_io.cpp eval_protocols.cpp)
target_include_directories(eval_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(eval_common PUBLIC tracker_eval apps_base)

add_executable(depthmot-eval eval_main.cpp)
target_link_libraries(depthmot-eval PRIVATE eval_common)

add_executable(depthmot-bench bench_main.cpp bench_ops.cpp bench_model.cpp bench_tracker.cpp bench_loader.cpp)
target_link_libraries(depthmot-bench PRIVATE apps_common train)

add_executable(depthmot-synth synth_main.cpp)
target_link_libraries(depthmot-synth PRIVATE apps_common)
