add_library(tracker STATIC
  box.cpp
  lap.cpp
  kalman.cpp
  byte_tracker.cpp
  cascade.cpp
  cmc.cpp
  sort.cpp
)
target_include_directories(tracker PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tracker PUBLIC Eigen3::Eigen)
