// SPDX-License-Identifier: Apache-2.0
//
// The models shipped in models/, compiled into the binary (the description
// and the ONNX bytes) so that the server runs with no files beside it. A
// deployment may still load another model from files.

#ifndef DIVERLINK_PERCEPTION_BUILTIN_MODELS_H_
#define DIVERLINK_PERCEPTION_BUILTIN_MODELS_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "perception/onnx_detector.h"

namespace diverlink::perception {

// The built-in diver detector: the compact model of models/diver-compact.
inline constexpr absl::string_view kDefaultDiverModel = "diver-compact";

// The built-in hand-gesture classifier (OnnxClassifier): the paper's 32x32
// CNN of models/gesture-cnn, the ten gestures in gestures.md's order.
inline constexpr absl::string_view kDefaultGestureModel = "gesture-cnn";

// The built-in end-to-end gesture detector (pipeline B,
// DetectorGestureRecognizer): the centre grid of models/gesture-detector.
inline constexpr absl::string_view kDefaultGestureDetector = "gesture-detector";

// Names of the built-in models, sorted.
std::vector<std::string> BuiltinModelNames();

// Loads and checks the built-in model `name` (its source reads
// "builtin:NAME"). NOT_FOUND for an unknown name.
absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>>
LoadBuiltinDetectorModel(absl::string_view name);

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_BUILTIN_MODELS_H_
