# SPDX-License-Identifier: Apache-2.0
include(GoogleTest)

# diverlink_test(<name> <source> <libraries>...): a GoogleTest binary whose
# tests CTest lists one by one.
function(diverlink_test name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest_main GTest::gmock diverlink_warnings)
  target_compile_definitions(${name} PRIVATE
    DIVERLINK_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    DIVERLINK_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endfunction()

diverlink_test(grammar_test grammar_test.cc diverlink_fsm)
diverlink_test(decoder_test decoder_test.cc diverlink_fsm)
diverlink_test(image_decoder_test image_decoder_test.cc diverlink_perception)
