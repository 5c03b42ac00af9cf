# SPDX-License-Identifier: Apache-2.0
# diverlink-batch: recorded missions through a server, results as JSON lines.
add_library(diverlink_batch STATIC batch.cc progress.cc)
target_include_directories(diverlink_batch PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_batch
  PUBLIC diverlink_pilot_config_proto diverlink_results_log diverlink_api_proto absl::statusor absl::time
  PRIVATE diverlink_pilot diverlink_frame_source diverlink_client absl::strings absl::str_format
          diverlink_warnings)

add_executable(diverlink-batch main.cc)
target_link_libraries(diverlink-batch PRIVATE diverlink_batch diverlink_pilot diverlink_pilot_config
                      diverlink_connection_flags diverlink_client absl::flags absl::flags_parse
                      absl::flags_usage absl::strings diverlink_warnings)
install(TARGETS diverlink-batch RUNTIME DESTINATION bin)
