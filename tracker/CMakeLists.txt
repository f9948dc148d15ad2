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

# Tracking metrics identical to TrackEval (HOTA, CLEAR, Identity); Eigen only.
add_library(tracker_eval STATIC
  eval/metrics.cpp
  eval/clear.cpp
  eval/hota.cpp
  eval/identity.cpp
  eval/text.cpp
  eval/seqinfo.cpp
  eval/readers.cpp
  eval/protocols.cpp
  eval/report.cpp
)
target_include_directories(tracker_eval PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tracker_eval PUBLIC tracker Eigen3::Eigen Threads::Threads)
