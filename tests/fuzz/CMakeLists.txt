# libFuzzer targets, one per reader (docs/reliability.md, "Fuzzing"; scripts/fuzz.sh builds and runs them).
# Configured by the top-level CMakeLists.txt instead of the libraries when DEPTHMOT_FUZZ is ON (preset
# "fuzz", clang): the readers' sources and what they need are compiled here into one static library with
# -fsanitize=fuzzer-no-link (coverage instrumentation) plus ASan and UBSan, so the build stays short; the
# static library lets each target link only the objects it uses.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "DEPTHMOT_FUZZ needs clang (libFuzzer), got ${CMAKE_CXX_COMPILER_ID}: use the 'fuzz' preset")
endif()

set(sanitizers -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
set(root ${PROJECT_SOURCE_DIR})

add_library(fuzz_readers STATIC
  # core: the checkpoint and JSON readers, and the tensors they return
  ${root}/core/io/json.cpp
  ${root}/core/io/safetensors.cpp
  ${root}/core/io/zip.cpp
  ${root}/core/io/pickle.cpp
  ${root}/core/io/pth.cpp
  ${root}/core/io/atomic_file.cpp
  ${root}/core/io/image_header.cpp
  ${root}/core/io/media_files.cpp
  ${root}/core/frame_range.cpp
  ${root}/core/shape.cpp
  ${root}/core/storage.cpp
  ${root}/core/tensor.cpp
  ${root}/core/autograd/node.cpp
  ${root}/core/autograd/engine.cpp
  ${root}/core/autograd/anomaly.cpp
  ${root}/core/profiler.cpp
  ${root}/core/random.cpp
  ${root}/core/ops/elementwise.cpp
  ${root}/core/ops/reduce.cpp
  # tracker/eval: MOTChallenge text files and seqinfo.ini
  ${root}/tracker/eval/readers.cpp
  ${root}/tracker/eval/seqinfo.cpp
  ${root}/tracker/eval/text.cpp
  ${root}/tracker/eval/metrics.cpp
  ${root}/tracker/eval/clear.cpp
  ${root}/tracker/eval/hota.cpp
  ${root}/tracker/eval/identity.cpp
  ${root}/tracker/lap.cpp
  # apps/pipeline: detection files, warp files, the network input of an image
  ${root}/apps/pipeline/track_io.cpp
  ${root}/apps/pipeline/gmc.cpp
  ${root}/apps/pipeline/preprocess.cpp
  # train: the dataset layouts and their camera files
  ${root}/train/datasets.cpp
  ${root}/train/video_frames.cpp
  ${root}/train/jde_dataset.cpp
  ${root}/depth/camera_files.cpp
)
target_include_directories(fuzz_readers PUBLIC ${root} ${OpenCV_INCLUDE_DIRS})
# No video decoding (and so no libgomp beside libomp): the readers fuzzed list files, they decode none.
target_compile_definitions(fuzz_readers PRIVATE DEPTHMOT_NO_VIDEO=1)
target_compile_options(fuzz_readers PUBLIC ${sanitizers} PRIVATE -fsanitize=fuzzer-no-link)
target_link_options(fuzz_readers PUBLIC -fsanitize=address,undefined)
target_link_libraries(fuzz_readers PUBLIC OpenMP::OpenMP_CXX Eigen3::Eigen Threads::Threads ${OpenCV_LIBS})

set(fuzz_targets json safetensors pth zip pickle eval_text seqinfo detections warp datasets jde image)
foreach(t IN LISTS fuzz_targets)
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  target_compile_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${t} PRIVATE fuzz_readers)
  list(APPEND fuzz_executables fuzz_${t})
endforeach()
add_custom_target(fuzz_all DEPENDS ${fuzz_executables})
# scripts/fuzz.sh reads the list of targets from here.
file(GENERATE OUTPUT ${PROJECT_BINARY_DIR}/fuzz_targets.txt CONTENT "${fuzz_targets}\n")
