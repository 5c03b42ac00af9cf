// SPDX-License-Identifier: Apache-2.0
//
// The paper's own gesture pipeline (pipeline A): hand regions from colour,
// contours and a contour bank (hand_regions.h), each region cropped and
// classified by the 32x32 CNN (gesture_classifier.h), then the diver's two
// hands picked and their sides named (gesture_recognizer.h). The hands it
// reports are cached for the next frames' outlier rejection.

#ifndef DIVERLINK_PERCEPTION_REGION_GESTURE_RECOGNIZER_H_
#define DIVERLINK_PERCEPTION_REGION_GESTURE_RECOGNIZER_H_

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "perception/gesture_classifier.h"
#include "perception/gesture_recognizer.h"
#include "perception/hand_regions.h"

namespace diverlink::perception {

struct RegionGestureOptions {
  HandRegionOptions regions;
  // A region is a hand only when its best class has at least this
  // probability.
  float min_confidence = 0.5f;
  // Two hands of one class must have centres this share of the image width
  // apart (gestures.md: the authors' 50 px at their 800 px wide frames).
  float min_same_class_gap = kMinSameClassGap;
};

class RegionGestureRecognizer : public GestureRecognizer {
 public:
  // INVALID_ARGUMENT without a bank, or when `classifier` is not a crop
  // classifier of the ten gestures (GestureClassifier::Create).
  static absl::StatusOr<std::unique_ptr<RegionGestureRecognizer>> Create(
      RegionGestureOptions options, std::shared_ptr<const ContourBank> bank,
      std::shared_ptr<const LoadedDetectorModel> classifier);

  absl::StatusOr<std::vector<HandDetection>> Recognize(
      const cv::Mat& bgr, absl::Time time) override;
  void Reset() override { selector_.Reset(); }

  // The regions of the last frame, for tools that draw them.
  const std::vector<HandRegion>& last_regions() const { return regions_; }

 private:
  RegionGestureRecognizer(RegionGestureOptions options,
                          std::shared_ptr<const ContourBank> bank,
                          std::unique_ptr<GestureClassifier> classifier);

  RegionGestureOptions options_;
  HandRegionSelector selector_;
  std::unique_ptr<GestureClassifier> classifier_;
  std::vector<HandRegion> regions_;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_REGION_GESTURE_RECOGNIZER_H_
