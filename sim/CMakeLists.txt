# SPDX-License-Identifier: Apache-2.0
# The synthetic underwater world: renderer, scenarios and diverlink-synth.
diverlink_proto_library(diverlink_sim_proto PROTOS sim/scenario.proto PROTO_ROOT ${PROJECT_SOURCE_DIR})

add_library(diverlink_sim STATIC
  actors.cc aqua.cc camera.cc dataset.cc hand.cc renderer.cc simulation.cc texture.cc truth_json.cc water.cc
  world.cc)
target_include_directories(diverlink_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_sim
  PUBLIC diverlink_sim_proto diverlink_fsm Eigen3::Eigen ${OpenCV_LIBS} absl::status absl::statusor
  PRIVATE diverlink_common diverlink_perception absl::strings absl::str_format diverlink_warnings)

add_executable(diverlink-synth synth_main.cc)
target_link_libraries(diverlink-synth PRIVATE diverlink_sim diverlink_perception absl::flags absl::flags_parse
                      absl::flags_usage absl::strings absl::str_format diverlink_warnings)
install(TARGETS diverlink-synth RUNTIME DESTINATION bin)
