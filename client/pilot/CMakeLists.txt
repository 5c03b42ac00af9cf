# SPDX-License-Identifier: Apache-2.0
# diverlink-pilot: the robot's onboard client. The controller (PIDs, servo,
# instruction executor) knows nothing of gRPC; the runner streams frames and
# results, and the links command the robot.
diverlink_proto_library(diverlink_pilot_config_proto PROTOS client/pilot/pilot_config.proto
  PROTO_ROOT ${PROJECT_SOURCE_DIR} IMPORTS ${PROJECT_SOURCE_DIR}/proto diverlink_api_proto)

add_library(diverlink_pilot_control STATIC pid.cc servo.cc executor.cc controller.cc)
target_include_directories(diverlink_pilot_control PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_pilot_control
  PUBLIC diverlink_pilot_config_proto diverlink_api_proto absl::status absl::statusor absl::time
  PRIVATE diverlink_common absl::strings diverlink_warnings)

# The defaults, config/pilot.textproto, embedded so the binary needs no file.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/config/pilot.textproto)
file(READ ${PROJECT_SOURCE_DIR}/config/pilot.textproto PILOT_CONFIG_TEXT)
configure_file(builtin_config.cc.in ${CMAKE_CURRENT_BINARY_DIR}/builtin_config.cc @ONLY)
add_library(diverlink_pilot_config STATIC config.cc ${CMAKE_CURRENT_BINARY_DIR}/builtin_config.cc)
target_include_directories(diverlink_pilot_config PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_pilot_config
  PUBLIC diverlink_pilot_config_proto absl::statusor
  PRIVATE diverlink_common absl::strings diverlink_warnings)

# The runtime: the session link, the live runner and the closed loop over
# the sim.
add_library(diverlink_pilot STATIC session_link.cc pilot.cc sim_world.cc closed_loop.cc)
target_include_directories(diverlink_pilot PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_pilot
  PUBLIC diverlink_pilot_control diverlink_pilot_config diverlink_client diverlink_frame_source
         diverlink_results_log diverlink_sim ${OpenCV_LIBS} diverlink_common
  PRIVATE absl::strings absl::str_format diverlink_warnings)

# The robot links: UDP JSON always, ROS 1 when built with it.
include(udp.cmake)
include(ros.cmake)

add_executable(diverlink-pilot main.cc)
target_link_libraries(diverlink-pilot PRIVATE diverlink_pilot diverlink_pilot_udp diverlink_connection_flags diverlink_common
                      absl::flags absl::flags_parse absl::flags_usage absl::strings diverlink_warnings)
if(TARGET diverlink_pilot_ros)
  target_link_libraries(diverlink-pilot PRIVATE diverlink_pilot_ros)
endif()
install(TARGETS diverlink-pilot RUNTIME DESTINATION bin)
