# SPDX-License-Identifier: Apache-2.0
# Evaluation tools: diverlink-eval (the MDPM tracker's, the diver
# detector's and the gesture pipeline's accuracy on synthetic and real
# frames; see README.md).
add_library(diverlink_eval STATIC diver_eval.cc gesture_eval.cc marker_eval.cc mdpm_eval.cc mdpm_figure.cc mdpm_metrics.cc)
target_include_directories(diverlink_eval PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_eval
  PUBLIC diverlink_perception diverlink_sim diverlink_fsm ${OpenCV_LIBS}
  PRIVATE absl::strings absl::str_format diverlink_warnings)

add_executable(diverlink-eval main.cc)
target_link_libraries(diverlink-eval PRIVATE diverlink_eval absl::flags absl::flags_parse
                      absl::flags_usage absl::strings diverlink_warnings)
install(TARGETS diverlink-eval RUNTIME DESTINATION bin)

if(DIVERLINK_BUILD_TESTS)
  add_executable(mdpm_metrics_test mdpm_metrics_test.cc)
  target_link_libraries(mdpm_metrics_test PRIVATE diverlink_eval GTest::gtest_main
                        diverlink_warnings)
  gtest_discover_tests(mdpm_metrics_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
  # A one-cell run of `diverlink-eval markers` (stand-in hand pipelines).
  add_executable(marker_eval_test marker_eval_test.cc)
  target_link_libraries(marker_eval_test PRIVATE diverlink_eval GTest::gtest_main
                        diverlink_warnings)
  gtest_discover_tests(marker_eval_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
  add_executable(gesture_eval_test gesture_eval_test.cc)
  target_link_libraries(gesture_eval_test PRIVATE diverlink_eval GTest::gtest_main
                        diverlink_warnings)
  gtest_discover_tests(gesture_eval_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60)
endif()
