# SPDX-License-Identifier: Apache-2.0
# Small pieces every module shares: protobuf text-format files, protobuf
# times, JSON strings, a mutex ThreadSanitizer can see, a clock that never
# steps.
add_library(diverlink_common STATIC textproto.cc proto_time.cc json.cc clock.cc)
target_include_directories(diverlink_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_common
  PUBLIC protobuf::libprotobuf absl::status absl::strings absl::time Threads::Threads
  PRIVATE diverlink_warnings)
