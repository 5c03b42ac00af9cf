# SPDX-License-Identifier: Apache-2.0
#
# diverlink_proto_library(<target> PROTOS <file.proto>... [GRPC]
#                         [PROTO_ROOT <dir>] [IMPORTS <dir> <library>]...)
# Compiles .proto files (paths relative to PROTO_ROOT, default the current
# source dir) into a static library whose headers are included as
# "<path>/<name>.pb.h" (and .grpc.pb.h with GRPC). IMPORTS names the root
# and the library of protos the files import.
function(diverlink_proto_library target)
  cmake_parse_arguments(ARG "GRPC" "PROTO_ROOT" "PROTOS;IMPORTS" ${ARGN})
  set(import_args)
  set(import_libs)
  while(ARG_IMPORTS)
    list(POP_FRONT ARG_IMPORTS import_dir import_lib)
    list(APPEND import_args --proto_path=${import_dir})
    list(APPEND import_libs ${import_lib})
  endwhile()
  if(NOT ARG_PROTO_ROOT)
    set(ARG_PROTO_ROOT ${CMAKE_CURRENT_SOURCE_DIR})
  endif()
  set(out_dir ${CMAKE_BINARY_DIR}/generated)
  file(MAKE_DIRECTORY ${out_dir})
  set(srcs)
  foreach(proto ${ARG_PROTOS})
    get_filename_component(dir ${proto} DIRECTORY)
    get_filename_component(stem ${proto} NAME_WE)
    set(base ${out_dir}/${dir}/${stem})
    set(outputs ${base}.pb.cc ${base}.pb.h)
    set(plugin_args)
    if(ARG_GRPC)
      list(APPEND outputs ${base}.grpc.pb.cc ${base}.grpc.pb.h)
      set(plugin_args --grpc_out=${out_dir} --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>)
    endif()
    add_custom_command(
      OUTPUT ${outputs}
      COMMAND protobuf::protoc --proto_path=${ARG_PROTO_ROOT} ${import_args} --cpp_out=${out_dir} ${plugin_args}
              ${ARG_PROTO_ROOT}/${proto}
      DEPENDS ${ARG_PROTO_ROOT}/${proto} protobuf::protoc
      COMMENT "protoc ${proto}"
      VERBATIM)
    list(APPEND srcs ${base}.pb.cc)
    if(ARG_GRPC)
      list(APPEND srcs ${base}.grpc.pb.cc)
    endif()
  endforeach()
  add_library(${target} STATIC ${srcs})
  target_include_directories(${target} SYSTEM PUBLIC ${out_dir})
  target_link_libraries(${target} PUBLIC protobuf::libprotobuf ${import_libs})
  if(ARG_GRPC)
    target_link_libraries(${target} PUBLIC gRPC::grpc++)
  endif()
endfunction()
