cmake_minimum_required(VERSION 3.20)
project(depthmot VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DEPTHMOT_NATIVE "Compile with -march=native" ON)
option(DEPTHMOT_BUILD_TESTS "Build the Catch2 test suite" ON)
# OpenCV's videoio pulls in FFmpeg and, through it, GCC's libgomp: the ThreadSanitizer build (LLVM's libomp
# alone) turns video decoding in training off.
option(DEPTHMOT_VIDEO "Decode training sequences given as a video (train/video_frames.h)" ON)
# mpirun / srun data parallelism (train/distributed.h); without MPI the binaries are single-process.
option(DEPTHMOT_MPI "Data-parallel training over MPI when an MPI is found (libopenmpi-dev)" ON)
set(DEPTHMOT_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined (preset 'sanitize')")
option(DEPTHMOT_FUZZ "Build only the libFuzzer targets of tests/fuzz (clang; preset 'fuzz', scripts/fuzz.sh)" OFF)

set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
add_compile_options(-Wall -Wextra)
if(DEPTHMOT_NATIVE)
  add_compile_options(-march=native)
endif()
if(DEPTHMOT_SANITIZE)
  # Every report is fatal (no recovery), so a test with a memory error or undefined behaviour fails.
  add_compile_options(-fsanitize=${DEPTHMOT_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${DEPTHMOT_SANITIZE})
endif()
# GCC 12's SLP vectorizer miscompiles aggregates with std::array members under AVX-512: a defaulted
# `Conv2dOptions o = {}` argument arrived with padding {1, 0} (regression test: "nn::Conv2d /
# ConvTranspose2d keep the options they are given"). Our kernels vectorise with intrinsics and loop
# vectorisation, which stay on.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  add_compile_options(-fno-tree-slp-vectorize)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio video calib3d objdetect)

# The fuzz build compiles only the readers' sources into its targets (tests/fuzz/CMakeLists.txt), not the
# libraries below, so that it stays a few minutes long.
find_package(OpenMP REQUIRED)
if(DEPTHMOT_MPI AND NOT DEPTHMOT_FUZZ)
  find_package(MPI COMPONENTS CXX)
  if(NOT MPI_CXX_FOUND)
    message(STATUS "MPI not found: depthmot-train is single-process (install libopenmpi-dev for mpirun)")
  endif()
endif()
if(DEPTHMOT_FUZZ)
  add_subdirectory(tests/fuzz)
  return()
endif()

add_subdirectory(core)
add_subdirectory(nn)
add_subdirectory(depth)
add_subdirectory(train)
add_subdirectory(tracker)
add_subdirectory(apps)

if(DEPTHMOT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
