# SPDX-License-Identifier: Apache-2.0
# The UDP JSON link to a bridge on the robot (udp_aqua_link.h). Included from
# client/pilot/CMakeLists.txt; needs only POSIX sockets and abseil.
add_library(diverlink_pilot_udp STATIC ${CMAKE_CURRENT_LIST_DIR}/udp_aqua_link.cc)
target_include_directories(diverlink_pilot_udp PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_pilot_udp PUBLIC absl::status absl::statusor absl::time
                      PRIVATE absl::strings diverlink_warnings)
