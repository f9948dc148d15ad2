add_library(train STATIC
  losses.cpp
  targets.cpp
)
target_include_directories(train PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(train PUBLIC nn core)
