add_library(depth STATIC
  resnet.cpp
  depth_decoder.cpp
  pose.cpp
  dla_depth.cpp
  geometry.cpp
  camera.cpp
  losses.cpp
  metrics.cpp
  models.cpp
  camera_files.cpp
)
target_include_directories(depth PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(depth PUBLIC nn core)
