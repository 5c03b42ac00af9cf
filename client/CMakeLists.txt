# SPDX-License-Identifier: Apache-2.0
# Programs that use the API, and the client library they share.
add_library(diverlink_client STATIC connection.cc session_stream.cc scripted_session.cc)
target_include_directories(diverlink_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_client PUBLIC diverlink_api_proto gRPC::grpc++ absl::statusor absl::time
                      PRIVATE diverlink_common absl::strings diverlink_warnings)

# --tls_ca, --tls_cert, --tls_key, --tls_server_name, --token_file.
add_library(diverlink_connection_flags STATIC connection_flags.cc)
target_link_libraries(diverlink_connection_flags PUBLIC diverlink_client PRIVATE absl::flags
                      diverlink_warnings)

# Frames from cameras, video files and image folders (the pilot, the batch).
add_library(diverlink_frame_source STATIC frame_source.cc)
target_include_directories(diverlink_frame_source PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_frame_source PUBLIC ${OpenCV_LIBS} absl::statusor absl::time
                      PRIVATE diverlink_common absl::strings diverlink_warnings)

# Results as JSON lines (the pilot's --results, the batch's --out).
add_library(diverlink_results_log STATIC results_log.cc)
target_include_directories(diverlink_results_log PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_results_log PUBLIC diverlink_api_proto absl::statusor
                      PRIVATE diverlink_common absl::strings diverlink_warnings)

add_executable(diverlink-script script_main.cc)
target_link_libraries(diverlink-script PRIVATE diverlink_client diverlink_connection_flags absl::flags absl::flags_parse
                      absl::flags_usage absl::strings diverlink_warnings)
install(TARGETS diverlink-script RUNTIME DESTINATION bin)
add_subdirectory(pilot)
add_subdirectory(console)
add_subdirectory(batch)
