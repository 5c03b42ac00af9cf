# SPDX-License-Identifier: Apache-2.0
# Perception algorithms on camera frames (no gRPC): image decoding, diver
# detectors (MDPM, ONNX networks through OpenCV DNN), the box tracker,
# hand-gesture recognition and marker cards read as gestures.
diverlink_proto_library(diverlink_detector_model_proto PROTOS perception/detector_model.proto
  PROTO_ROOT ${PROJECT_SOURCE_DIR})
diverlink_proto_library(diverlink_marker_deck_proto PROTOS perception/marker_deck.proto
  PROTO_ROOT ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_marker_deck_proto PUBLIC diverlink_grammar_proto)

# Compile the shipped models into the library (builtin_models.h).
set(DIVER_COMPACT_DIR ${PROJECT_SOURCE_DIR}/models/diver-compact)
set(GESTURE_CNN_DIR ${PROJECT_SOURCE_DIR}/models/gesture-cnn)
set(GESTURE_DETECTOR_DIR ${PROJECT_SOURCE_DIR}/models/gesture-detector)
file(READ ${DIVER_COMPACT_DIR}/model.textproto DIVER_COMPACT_DESCRIPTION)
file(READ ${GESTURE_CNN_DIR}/model.textproto GESTURE_CNN_DESCRIPTION)
file(READ ${GESTURE_DETECTOR_DIR}/model.textproto GESTURE_DETECTOR_DESCRIPTION)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  ${DIVER_COMPACT_DIR}/model.textproto ${GESTURE_CNN_DIR}/model.textproto
  ${GESTURE_DETECTOR_DIR}/model.textproto)
configure_file(builtin_models.cc.in ${CMAKE_CURRENT_BINARY_DIR}/builtin_models.cc @ONLY)
set_source_files_properties(${CMAKE_CURRENT_BINARY_DIR}/builtin_models.cc
  PROPERTIES OBJECT_DEPENDS "${DIVER_COMPACT_DIR}/model.onnx;${GESTURE_CNN_DIR}/model.onnx;${GESTURE_DETECTOR_DIR}/model.onnx")

# The reference hand outlines of the region selector (hand_regions.h).
set(HAND_CONTOURS_FILE ${PROJECT_SOURCE_DIR}/models/hand-contours/bank.yml)
file(READ ${HAND_CONTOURS_FILE} HAND_CONTOURS_YAML)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${HAND_CONTOURS_FILE})
configure_file(builtin_contour_bank.cc.in ${CMAKE_CURRENT_BINARY_DIR}/builtin_contour_bank.cc @ONLY)
# The bank is one long literal; compilers take far longer ones than the
# 64 KiB the standard promises, which -Wpedantic (clang) warns of.
set_source_files_properties(${CMAKE_CURRENT_BINARY_DIR}/builtin_contour_bank.cc
                            PROPERTIES COMPILE_OPTIONS -Wno-overlength-strings)

# The built-in marker card deck (markers.h).
set(DEFAULT_MARKER_DECK_FILE ${PROJECT_SOURCE_DIR}/config/markers/default.textproto)
file(READ ${DEFAULT_MARKER_DECK_FILE} DEFAULT_MARKER_DECK)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${DEFAULT_MARKER_DECK_FILE})
configure_file(builtin_marker_deck.cc.in ${CMAKE_CURRENT_BINARY_DIR}/builtin_marker_deck.cc @ONLY)

add_library(diverlink_perception STATIC
  image_decoder.cc mdpm.cc mdpm_detector.cc box_tracker.cc detector_outputs.cc onnx_detector.cc onnx_network.cc onnx_classifier.cc
  gesture_recognizer.cc hand_regions.cc gesture_classifier.cc region_gesture_recognizer.cc detector_gesture_recognizer.cc gesture_vote.cc
  markers.cc ${CMAKE_CURRENT_BINARY_DIR}/builtin_models.cc ${CMAKE_CURRENT_BINARY_DIR}/builtin_contour_bank.cc
  ${CMAKE_CURRENT_BINARY_DIR}/builtin_marker_deck.cc)
target_include_directories(diverlink_perception PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_perception PUBLIC diverlink_detector_model_proto diverlink_marker_deck_proto diverlink_fsm ${OpenCV_LIBS} Eigen3::Eigen absl::status absl::statusor absl::strings absl::time
  PRIVATE diverlink_common diverlink_warnings)
