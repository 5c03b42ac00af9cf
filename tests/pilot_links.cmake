# SPDX-License-Identifier: Apache-2.0
# Tests of the pilot's robot links (client/pilot/udp.cmake, ros.cmake).
# Included from tests/CMakeLists.txt.
diverlink_test(pilot_udp_link_test ${CMAKE_CURRENT_LIST_DIR}/pilot_udp_link_test.cc
  diverlink_pilot_udp absl::strings absl::time)

# The ROS test starts its own rosmaster and checks the wire with rostopic
# (Debian's ros-core; rostopic decodes with python3-geometry-msgs). A missing
# program fails the test with a message naming the package rather than
# skipping it: with the ROS option on, the link must be tested.
if(TARGET diverlink_pilot_ros)
  find_program(DIVERLINK_ROSMASTER_PROGRAM rosmaster)
  find_program(DIVERLINK_ROSTOPIC_PROGRAM rostopic)
  diverlink_test(pilot_ros_link_test ${CMAKE_CURRENT_LIST_DIR}/pilot_ros_link_test.cc
    diverlink_pilot_ros PkgConfig::DIVERLINK_ROS absl::strings absl::time)
  # C++17, as for the library: ROS 1 message headers do not compile as C++20.
  set_target_properties(pilot_ros_link_test PROPERTIES CXX_STANDARD 17)
  target_compile_definitions(pilot_ros_link_test PRIVATE
    DIVERLINK_ROSMASTER="${DIVERLINK_ROSMASTER_PROGRAM}"
    DIVERLINK_ROSTOPIC="${DIVERLINK_ROSTOPIC_PROGRAM}")
endif()
