add_library(nn STATIC
  module.cpp
  layers.cpp
  fused.cpp
  seeded.cpp
  dla.cpp
)
target_include_directories(nn PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(nn PUBLIC core)
