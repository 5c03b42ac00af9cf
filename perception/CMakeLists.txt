# SPDX-License-Identifier: Apache-2.0
# Perception algorithms on camera frames (no gRPC): image decoding, diver
# detectors (MDPM, ONNX networks through OpenCV DNN) and the box tracker.
diverlink_proto_library(diverlink_detector_model_proto PROTOS perception/detector_model.proto
  PROTO_ROOT ${PROJECT_SOURCE_DIR})
add_library(diverlink_perception STATIC
  image_decoder.cc mdpm.cc box_tracker.cc detector_outputs.cc onnx_detector.cc)
target_include_directories(diverlink_perception PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(diverlink_perception PUBLIC diverlink_detector_model_proto ${OpenCV_LIBS} Eigen3::Eigen absl::status absl::statusor absl::strings absl::time
  PRIVATE diverlink_common diverlink_warnings)
