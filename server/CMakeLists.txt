# SPDX-License-Identifier: Apache-2.0
# diverlinkd: adapts perception/ and fsm/ to the gRPC API.
diverlink_proto_library(diverlink_server_config_proto PROTOS server/config.proto PROTO_ROOT ${PROJECT_SOURCE_DIR})
diverlink_proto_library(diverlink_access_proto PROTOS server/access.proto PROTO_ROOT ${PROJECT_SOURCE_DIR})

# Who may call what (the access file); no gRPC.
add_library(diverlink_access STATIC access.cc)
target_include_directories(diverlink_access PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_access PUBLIC diverlink_access_proto absl::status absl::statusor
                      absl::strings PRIVATE diverlink_common OpenSSL::Crypto diverlink_warnings)

add_library(diverlink_server STATIC
  analysis_gate.cc convert.cc frame_queue.cc log.cc metrics.cc metrics_endpoint.cc options.cc pipeline_cache.cc
  server.cc server_metrics.cc service.cc session.cc session_registry.cc watch_queue.cc)
target_include_directories(diverlink_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_server
  PUBLIC diverlink_api_proto diverlink_access diverlink_fsm diverlink_perception gRPC::grpc++
         diverlink_common absl::time absl::status absl::statusor
  PRIVATE diverlink_server_config_proto gRPC::grpc++_reflection absl::flat_hash_set absl::strings absl::str_format
          PkgConfig::HTTPLIB diverlink_warnings)
target_compile_definitions(diverlink_server PRIVATE DIVERLINK_VERSION="${PROJECT_VERSION}")

add_executable(diverlinkd main.cc)
target_link_libraries(diverlinkd PRIVATE diverlink_server absl::flags absl::flags_parse absl::flat_hash_set
                      absl::flags_reflection absl::flags_usage diverlink_warnings)
install(TARGETS diverlinkd RUNTIME DESTINATION bin)
