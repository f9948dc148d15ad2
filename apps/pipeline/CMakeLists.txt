# The tracking pipeline behind depthmot-track: frames in (OpenCV), network outputs decoded, camera motion,
# the trackers, results / JSON lines / renderings out.
add_library(pipeline STATIC
  preprocess.cpp
  decode.cpp
  gmc.cpp
  camera_truth.cpp
  track_io.cpp
  render.cpp
  tracking.cpp
  track_options.cpp
  validate.cpp
  hog.cpp
)
target_include_directories(pipeline PUBLIC ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(pipeline PUBLIC cli tracker_eval tracker depth nn core ${OpenCV_LIBS})
