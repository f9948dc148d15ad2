add_library(train STATIC
  losses.cpp
  objective.cpp
  targets.cpp
  datasets.cpp
  jde_dataset.cpp
  samples.cpp
  video_frames.cpp
  loader.cpp
  optim.cpp
  ema.cpp
  synth/world.cpp
  synth/render.cpp
  synth/detector.cpp
  synth/io.cpp
  checkpoint.cpp
  run_log.cpp
  trainer.cpp
  distributed.cpp
)
if(MPI_CXX_FOUND)
  target_compile_definitions(train PUBLIC DEPTHMOT_HAVE_MPI=1)
  target_link_libraries(train PUBLIC MPI::MPI_CXX)
endif()
if(NOT DEPTHMOT_VIDEO)
  target_compile_definitions(train PRIVATE DEPTHMOT_NO_VIDEO=1)
endif()
target_include_directories(train PUBLIC ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
# OpenCV decodes and warps the training images (datasets, samples); the synthetic world needs only Eigen.
target_link_libraries(train PUBLIC depth nn core Eigen3::Eigen Threads::Threads ${OpenCV_LIBS})
# The optimiser kernels round exactly as written (std::fma where PyTorch's vectorised kernels fuse); sqrt
# without errno lets Adam's loop vectorise (IEEE sqrt and division round the same in vector lanes).
set_source_files_properties(optim.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off;-fno-math-errno")
