# SPDX-License-Identifier: Apache-2.0
# The ROS 1 link (ros_aqua_link.h): geometry_msgs/TwistStamped through
# Debian's roscpp (libroscpp-dev, libgeometry-msgs-dev). Included from
# client/pilot/CMakeLists.txt.
#
# DIVERLINK_WITH_ROS defaults to ON where both are found. ON without them is
# an error, so that a build that asked for ROS never quietly lacks it; turn it
# off with -DDIVERLINK_WITH_ROS=OFF.
#
# Debian ships both a catkin-style CMake config and pkg-config files; the
# pkg-config ones give one imported target, where the catkin config would
# add catkin's custom targets to this project and fail the configure outright
# when any of its nine dependencies is missing. GLOBAL, so that tests/ can
# link the same target.
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(DIVERLINK_ROS QUIET IMPORTED_TARGET GLOBAL roscpp geometry_msgs)
endif()
option(DIVERLINK_WITH_ROS "Build the ROS 1 link (roscpp, geometry_msgs)" ${DIVERLINK_ROS_FOUND})

if(DIVERLINK_WITH_ROS)
  if(NOT DIVERLINK_ROS_FOUND)
    message(FATAL_ERROR "DIVERLINK_WITH_ROS is ON but pkg-config finds no roscpp and geometry_msgs: "
                        "install libroscpp-dev and libgeometry-msgs-dev (deploy/bootstrap.sh), "
                        "or configure with -DDIVERLINK_WITH_ROS=OFF")
  endif()
  message(STATUS "ROS 1 link: roscpp ${DIVERLINK_ROS_roscpp_VERSION}, geometry_msgs ${DIVERLINK_ROS_geometry_msgs_VERSION}")
  add_library(diverlink_pilot_ros STATIC ${CMAKE_CURRENT_LIST_DIR}/ros_aqua_link.cc)
  target_include_directories(diverlink_pilot_ros PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_definitions(diverlink_pilot_ros PUBLIC DIVERLINK_HAVE_ROS=1)
  # ROS 1's generated message headers use std::allocator<void>::rebind, which
  # C++20 removed, so whatever includes them is C++17. Mixing is safe: the
  # public header has no ROS types, and Debian's abseil fixes its ABI options
  # (absl::string_view etc. are its own types in every language mode).
  # tests/pilot_links.cmake does the same for the test.
  set_target_properties(diverlink_pilot_ros PROPERTIES CXX_STANDARD 17)
  target_link_libraries(diverlink_pilot_ros
    PUBLIC absl::status absl::statusor absl::time
    PRIVATE PkgConfig::DIVERLINK_ROS absl::strings diverlink_warnings)
endif()
