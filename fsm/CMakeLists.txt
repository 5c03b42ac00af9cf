# SPDX-License-Identifier: Apache-2.0
# The instruction decoder: no gRPC, no OpenCV.
diverlink_proto_library(diverlink_grammar_proto PROTOS fsm/grammar.proto PROTO_ROOT ${PROJECT_SOURCE_DIR})

# Embed config/grammar/*.textproto so the binaries need no files beside them.
file(GLOB grammar_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/config/grammar/*.textproto)
set(BUILTIN_GRAMMAR_ENTRIES "")
foreach(file ${grammar_files})
  get_filename_component(name ${file} NAME_WE)
  file(READ ${file} text)
  string(APPEND BUILTIN_GRAMMAR_ENTRIES "    {\"${name}\", R\"grammar(${text})grammar\"},\n")
endforeach()
configure_file(builtin_grammars.cc.in ${CMAKE_CURRENT_BINARY_DIR}/builtin_grammars.cc @ONLY)

add_library(diverlink_fsm STATIC grammar.cc decoder.cc ${CMAKE_CURRENT_BINARY_DIR}/builtin_grammars.cc)
target_include_directories(diverlink_fsm PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_fsm
  PUBLIC diverlink_grammar_proto diverlink_common absl::status absl::statusor absl::strings absl::time
  PRIVATE absl::flat_hash_map diverlink_warnings)
