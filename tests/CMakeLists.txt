# SPDX-License-Identifier: Apache-2.0
# diverlink_test(<name> <source> <libraries>... [REQUIRES_FIXTURE <fixture>]
#                [TIMEOUT <seconds>] [LABELS <label>...]): a GoogleTest
# binary whose tests CTest lists one by one (and runs after the fixture's
# setup test, when one is named), each with a timeout (default 120 s).
# Label "heavy": long sim runs that the sanitizer suites leave out.
# Label "transport": copies of a suite over another transport, which the
# ThreadSanitizer suite leaves out.
#
# DIVERLINK_TEST_SLOWDOWN: how many times slower than a release build the
# code under test runs here (the sanitizer presets set it). Every timeout
# below is stretched by it, and so is the time the tests give the code
# they run (tests/slowdown.h): a sanitizer's slowdown is no bug.
set(DIVERLINK_TEST_SLOWDOWN 1 CACHE STRING
    "How many times slower than a release build the tests' code runs")
function(diverlink_timeout out seconds)
  math(EXPR scaled "${seconds} * ${DIVERLINK_TEST_SLOWDOWN}")
  set(${out} ${scaled} PARENT_SCOPE)
endfunction()

function(diverlink_test name source)
  cmake_parse_arguments(ARG "" "REQUIRES_FIXTURE;TIMEOUT" "LABELS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  diverlink_timeout(ARG_TIMEOUT ${ARG_TIMEOUT})
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${ARG_UNPARSED_ARGUMENTS} GTest::gtest_main GTest::gmock diverlink_warnings)
  target_compile_definitions(${name} PRIVATE
    DIVERLINK_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    DIVERLINK_BINARY_DIR="${PROJECT_BINARY_DIR}"
    DIVERLINK_TEST_SLOWDOWN=${DIVERLINK_TEST_SLOWDOWN})
  set(fixture)
  if(ARG_REQUIRES_FIXTURE)
    set(fixture FIXTURES_REQUIRED ${ARG_REQUIRES_FIXTURE})
  endif()
  set(labels)
  if(ARG_LABELS)
    set(labels LABELS ${ARG_LABELS})
  endif()
  # NO_PRETTY_VALUES: every parameterized suite names its cases; CMake 3.25
  # would append gtest's printout of the parameter (raw bytes, with
  # addresses that change from build to build) to a named case.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 NO_PRETTY_VALUES
                       PROPERTIES TIMEOUT ${ARG_TIMEOUT} ${fixture} ${labels})
endfunction()

diverlink_test(grammar_test grammar_test.cc diverlink_fsm)
diverlink_test(decoder_test decoder_test.cc diverlink_fsm)
diverlink_test(image_decoder_test image_decoder_test.cc diverlink_perception)

# Support for tests that run the real server: a test-only copy of the
# reflection proto, and a harness that runs diverlinkd.
diverlink_proto_library(diverlink_test_grpc_proto
  PROTOS grpc/reflection/v1alpha/reflection.proto GRPC
  PROTO_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/proto)
target_link_libraries(diverlink_test_grpc_proto PUBLIC diverlink_health_proto)
add_library(diverlink_test_support STATIC server_process.cc)
target_include_directories(diverlink_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(diverlink_test_support PRIVATE DIVERLINK_BINARY_DIR="${PROJECT_BINARY_DIR}")
target_link_libraries(diverlink_test_support PUBLIC absl::statusor absl::time gRPC::grpc++ PRIVATE absl::strings diverlink_warnings)
diverlink_test(server_process_test server_process_test.cc diverlink_test_support absl::strings)

# The gesture detector tests borrow training_test's SSD layout example.
diverlink_test(server_integration_test server_integration_test.cc
  diverlink_test_support diverlink_client diverlink_test_grpc_proto diverlink_sim ${OpenCV_LIBS}
  REQUIRES_FIXTURE training_exports)
add_dependencies(server_integration_test diverlinkd)
# GCC 12's -Wrestrict misfires inside gtest's printing of protobuf messages
# (GCC bug 105329, std::string operator+ inlined).
target_compile_options(server_integration_test PRIVATE -Wno-restrict)
# Its ServerTest suite again over TLS, and over mTLS with tokens. Label
# "transport": the ThreadSanitizer suite leaves these copies out, since what
# they add is gRPC's own TLS code, which TSan cannot check (tests/tsan.supp).
diverlink_timeout(transport_timeout 120)
foreach(transport tls mtls)
  gtest_discover_tests(server_integration_test TEST_PREFIX "${transport}." TEST_FILTER "ServerTest.*"
                       DISCOVERY_TIMEOUT 60 NO_PRETTY_VALUES
                       PROPERTIES TIMEOUT ${transport_timeout} ENVIRONMENT DIVERLINK_TEST_TRANSPORT=${transport}
                                  FIXTURES_REQUIRED training_exports LABELS transport)
endforeach()

# The independent client: Debian's python3-grpcio, with stubs generated at
# test time from the same .proto.
add_test(NAME e2e_test
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/e2e/e2e_test.py
                 --server=$<TARGET_FILE:diverlinkd>
                 --proto_root=${PROJECT_SOURCE_DIR}/proto)
diverlink_timeout(e2e_timeout 180)
set_tests_properties(e2e_test PROPERTIES TIMEOUT ${e2e_timeout})

# The shipped example config parses and holds exactly the built-in defaults.
diverlink_test(options_test options_test.cc diverlink_server diverlink_test_support)

# The synthetic world.
diverlink_test(sim_renderer_test sim_renderer_test.cc diverlink_sim diverlink_test_support absl::strings)
add_dependencies(sim_renderer_test diverlink-synth)
diverlink_test(sim_hand_test sim_hand_test.cc diverlink_sim)
diverlink_test(sim_texture_test sim_texture_test.cc diverlink_sim)

# The MDPM diver tracker.
diverlink_test(mdpm_test mdpm_test.cc diverlink_perception)

# The Kalman box tracker.
diverlink_test(box_tracker_test box_tracker_test.cc diverlink_perception)

# The ONNX detectors, and the training scripts' readers, smoke run and SSD
# and YOLO layout examples (Debian's python3-torch), whose exports
# onnx_detector_test compares with PyTorch's outputs and runs end to end.
add_test(NAME training_test
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/training/tests/training_test.py
                 --synth=$<TARGET_FILE:diverlink-synth>
                 --export_dir=${PROJECT_BINARY_DIR}/training-smoke)
diverlink_timeout(training_timeout 300)
set_tests_properties(training_test PROPERTIES TIMEOUT ${training_timeout} FIXTURES_SETUP training_exports)
diverlink_test(onnx_detector_test onnx_detector_test.cc diverlink_perception REQUIRES_FIXTURE training_exports)
# The crop classifier (the gesture CNN), against the same smoke run.
diverlink_test(onnx_classifier_test onnx_classifier_test.cc diverlink_perception REQUIRES_FIXTURE training_exports)
# Frames of sim-drawn hands in water, for the gesture pipelines' tests.
add_library(diverlink_test_hands STATIC water_hands.cc)
target_include_directories(diverlink_test_hands PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_test_hands PUBLIC diverlink_fsm ${OpenCV_LIBS} PRIVATE diverlink_sim diverlink_warnings)
diverlink_test(gesture_classifier_test gesture_classifier_test.cc diverlink_perception diverlink_test_hands)

# Hand-region selection and the side rule of the gesture pipeline.
diverlink_test(hand_regions_test hand_regions_test.cc diverlink_perception diverlink_test_hands)

# The vote that steadies any recognizer's gestures over a hold.
diverlink_test(gesture_vote_test gesture_vote_test.cc diverlink_perception)

# Pipeline B: a gesture detector through the ONNX adapter (the SSD layout
# example of the same smoke run, its classes renamed to gestures).
diverlink_test(detector_gesture_recognizer_test detector_gesture_recognizer_test.cc diverlink_perception REQUIRES_FIXTURE training_exports)

# The pilot: its controller and instruction semantics, its robot links, and
# the closed loop through a real diverlinkd.
diverlink_test(pilot_control_test pilot_control_test.cc diverlink_pilot_control diverlink_pilot_config)
diverlink_test(pilot_executor_test pilot_executor_test.cc diverlink_pilot_control diverlink_pilot_config)
include(pilot_links.cmake)
diverlink_test(pilot_io_test pilot_io_test.cc diverlink_pilot diverlink_test_support)
diverlink_test(sim_aqua_test sim_aqua_test.cc diverlink_sim)
diverlink_test(pilot_session_link_test pilot_session_link_test.cc diverlink_pilot diverlink_test_support)
add_dependencies(pilot_session_link_test diverlinkd diverlink-impair)
diverlink_test(pilot_live_test pilot_live_test.cc diverlink_sim diverlink_test_support absl::strings)
add_dependencies(pilot_live_test diverlinkd diverlink-pilot diverlink-impair)
diverlink_test(pilot_closed_loop_test pilot_closed_loop_test.cc diverlink_pilot diverlink_test_support
  TIMEOUT 600 LABELS heavy)
add_dependencies(pilot_closed_loop_test diverlinkd)

# diverlink-batch: a recorded sim dive re-processed matches the pilot's live
# run of it; bad input fails alone and by name; its results file and
# progress text.
diverlink_test(batch_test batch_test.cc diverlink_batch diverlink_results_log diverlink_test_support
               absl::strings absl::str_format gRPC::grpc++)
add_dependencies(batch_test diverlinkd diverlink-pilot diverlink-batch diverlink-synth)

diverlink_test(mutex_test mutex_test.cc diverlink_common)
diverlink_test(clock_test clock_test.cc diverlink_common)
diverlink_test(frame_queue_test frame_queue_test.cc diverlink_server)
diverlink_test(session_registry_test session_registry_test.cc diverlink_server)
diverlink_test(analysis_gate_test analysis_gate_test.cc diverlink_server)
diverlink_test(pipeline_cache_test pipeline_cache_test.cc diverlink_server)

# diverlink-impair: latency, jitter, a bandwidth cap and cuts, in user space.
add_executable(diverlink-impair tools/impair_proxy.cc)
target_link_libraries(diverlink-impair PRIVATE absl::flags absl::flags_parse absl::strings
                      diverlink_common absl::time Threads::Threads diverlink_warnings)

# Access control: the policy alone, then over TLS and mTLS with a throwaway CA.
diverlink_test(access_test access_test.cc diverlink_access diverlink_test_support protobuf::libprotobuf)
diverlink_test(security_test security_test.cc diverlink_client diverlink_test_support absl::strings)
add_dependencies(security_test diverlinkd)

# The operator's console: its view, and the binary against a real server.
diverlink_test(console_view_test console_view_test.cc diverlink_console_view absl::strings)
diverlink_test(console_record_test console_record_test.cc diverlink_console_record diverlink_test_support)
diverlink_test(console_test console_test.cc diverlink_client diverlink_test_support diverlink_sim
               ${OpenCV_LIBS} absl::strings)
add_dependencies(console_test diverlinkd diverlink-console)

# Metrics: the registry's text format, and the server's endpoint counting a
# stream exactly.
diverlink_test(metrics_test metrics_test.cc diverlink_server diverlink_client diverlink_test_support
               PkgConfig::HTTPLIB absl::strings)
add_dependencies(metrics_test diverlinkd)
target_compile_definitions(metrics_test PRIVATE DIVERLINK_VERSION="${PROJECT_VERSION}")

# Deployment: the container, cluster and dashboard files, statically (no
# Docker, Kubernetes or Envoy here); then the install target and the
# systemd units' commands running a sim dive with metrics scraped.
add_test(NAME deploy_static_test
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/static_check_test.py
                 --repo=${PROJECT_SOURCE_DIR})
add_test(NAME install_test
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/install_test.py
                 --repo=${PROJECT_SOURCE_DIR} --build=${PROJECT_BINARY_DIR})
diverlink_timeout(install_timeout 300)
set_tests_properties(install_test PROPERTIES TIMEOUT ${install_timeout})

# Marker cards: the deck, the printable sheet read back, cards as hands, the
# rule between cards and hands; then the six test instructions shown as
# cards through a real server.
diverlink_test(markers_test markers_test.cc diverlink_perception diverlink_test_support ${OpenCV_LIBS})
add_dependencies(markers_test diverlink-synth)

# The sim's marker cards against the marker decoder (issue 11).
diverlink_test(sim_cards_test sim_cards_test.cc diverlink_sim diverlink_perception)
diverlink_test(marker_session_test marker_session_test.cc diverlink_perception diverlink_client
               diverlink_sim diverlink_test_support ${OpenCV_LIBS})
add_dependencies(marker_session_test diverlinkd)
