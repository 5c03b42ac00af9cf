# SPDX-License-Identifier: Apache-2.0
cmake_minimum_required(VERSION 3.25)
project(diverlink VERSION 0.1.0 DESCRIPTION "Diver following and gesture instructions for underwater robots" LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(DIVERLINK_BUILD_TESTS "Build the tests" ON)
option(DIVERLINK_BUILD_BENCHMARKS "Build the benchmarks" ON)
option(DIVERLINK_WERROR "Treat warnings as errors" OFF)
# libFuzzer targets (tests/fuzz/); needs clang and the `fuzz` preset's flags.
option(DIVERLINK_FUZZ "Build the libFuzzer targets" OFF)

find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio dnn aruco)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenSSL REQUIRED)
find_package(PkgConfig REQUIRED)
# The metrics endpoint's HTTP server (Debian's libcpp-httplib-dev).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

# Warnings for the project's own code (generated code and system headers are
# exempt: they are compiled as SYSTEM includes).
add_library(diverlink_warnings INTERFACE)
target_compile_options(diverlink_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                       -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Woverloaded-virtual)
# Clang checks the ABSL_GUARDED_BY annotations (the fuzz preset builds with
# it); GCC has no such analysis.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  target_compile_options(diverlink_warnings INTERFACE -Wthread-safety)
endif()
if(DIVERLINK_WERROR)
  target_compile_options(diverlink_warnings INTERFACE -Werror)
endif()

include(cmake/DiverlinkProto.cmake)

if(DIVERLINK_BUILD_TESTS)
  enable_testing()
  find_package(GTest CONFIG REQUIRED)
  include(GoogleTest)
endif()

add_subdirectory(common)
add_subdirectory(proto)
add_subdirectory(fsm)
add_subdirectory(perception)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(sim)
add_subdirectory(eval)

if(DIVERLINK_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(DIVERLINK_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(DIVERLINK_BUILD_BENCHMARKS)
  find_package(benchmark CONFIG REQUIRED)
  add_subdirectory(bench)
endif()
add_subdirectory(deploy)
