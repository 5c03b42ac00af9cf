# SPDX-License-Identifier: Apache-2.0
# libFuzzer targets: grammar files, the decoder's token streams, image
# decoding, and the whole request handler. Build them with the `fuzz`
# preset (clang, AddressSanitizer and UndefinedBehaviorSanitizer on all the
# project's code); scripts/fuzz.sh runs each on its corpus in corpus/.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "DIVERLINK_FUZZ needs clang (cmake --preset fuzz)")
endif()

function(diverlink_fuzzer name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARGN} diverlink_warnings)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

diverlink_fuzzer(fuzz_grammar diverlink_fsm)
diverlink_fuzzer(fuzz_decoder diverlink_fsm)
diverlink_fuzzer(fuzz_image diverlink_perception)
diverlink_fuzzer(fuzz_request diverlink_server)
