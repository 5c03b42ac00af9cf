# SPDX-License-Identifier: Apache-2.0
# Perception algorithms on camera frames (no gRPC): for now image decoding.
add_library(diverlink_perception STATIC image_decoder.cc mdpm.cc box_tracker.cc)
target_include_directories(diverlink_perception PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_perception PUBLIC ${OpenCV_LIBS} Eigen3::Eigen absl::status absl::statusor absl::strings absl::time PRIVATE diverlink_warnings)
