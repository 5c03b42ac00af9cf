# SPDX-License-Identifier: Apache-2.0
# diverlink-console: the topside operator's view of the sessions.
add_library(diverlink_console_view STATIC view.cc)
target_include_directories(diverlink_console_view PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_console_view PUBLIC diverlink_api_proto absl::time
                      PRIVATE diverlink_common absl::strings absl::str_format diverlink_warnings)

# --record: previews annotated with the results, written as a video.
add_library(diverlink_console_record STATIC record.cc)
target_include_directories(diverlink_console_record PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_console_record PUBLIC diverlink_api_proto ${OpenCV_LIBS}
                      absl::status absl::statusor absl::strings
                      PRIVATE diverlink_console_view absl::str_format diverlink_warnings)

add_executable(diverlink-console main.cc)
target_link_libraries(diverlink-console PRIVATE diverlink_console_view diverlink_console_record
                      diverlink_client diverlink_connection_flags diverlink_common diverlink_health_proto
                      absl::flags absl::flags_parse absl::flags_usage absl::strings
                      absl::str_format diverlink_warnings)
install(TARGETS diverlink-console RUNTIME DESTINATION bin)
