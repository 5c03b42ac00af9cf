// SPDX-License-Identifier: Apache-2.0
//
// Hand-region selection, the first half of the paper's gesture pipeline
// ("Region Selection"): Gaussian blur, colour segmentation in HSV, the
// contours of the segmented regions with their convex hull, hull centre,
// convexity defects and curvature points, rejection of outliers against the
// scale and place of the hands in recent frames, and matching against a bank
// of reference hand contours (one per gesture) to keep the regions most
// likely to be hands. The caller classifies the regions it returns.
//
// Colour ranges are absolute HSV (OpenCV's scale: H 0-179, S and V 0-255)
// or, for skin seen through water, relative to the water's own hue in the
// frame: water takes the red out of skin, so under water a hand is a region
// whose hue lies below the water's, whatever the water (docs/gestures.md).
//
// One selector serves one video stream (it caches the last hands); not
// thread-safe. The contour bank is immutable and may be shared.

#ifndef DIVERLINK_PERCEPTION_HAND_REGIONS_H_
#define DIVERLINK_PERCEPTION_HAND_REGIONS_H_

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "fsm/grammar.h"
#include "opencv2/core.hpp"

namespace diverlink::perception {

// A box in HSV. Hue bounds may wrap (low > high means low..179 and 0..high);
// with hue_relative_to_water they are offsets from the frame's water hue
// (-179..179) and do not wrap.
struct HandColourRange {
  int hue_low = 0, hue_high = 179;
  int sat_low = 0, sat_high = 255;
  int val_low = 0, val_high = 255;
  bool hue_relative_to_water = false;
};

// The shipped colour presets: "skin-air" (bare hands of light to dark skin
// in air), "skin-water" (bare hands under water, relative to the water's
// hue), "glove-black", "glove-blue", "glove-yellow", "glove-white".
// NOT_FOUND, listing the names, for any other name.
absl::StatusOr<std::vector<HandColourRange>> HandColourPreset(
    absl::string_view name);
std::vector<std::string> HandColourPresetNames();
// The union of the named presets' ranges, in order; the first unknown name
// fails as HandColourPreset does.
absl::StatusOr<std::vector<HandColourRange>> HandColourPresets(
    absl::Span<const std::string> names);

// Reference hand outlines, one or more per gesture, to tell hands from
// other regions of hand colour (faces, fins, the sea floor). Matching uses
// Hu-moment shape distances (cv::matchShapes, I1), so it is invariant to
// scale and rotation; the bank holds both hands' outlines.
class ContourBank {
 public:
  // From outlines in any units; INVALID_ARGUMENT for an outline with fewer
  // than 5 points or a degenerate area.
  static absl::StatusOr<std::shared_ptr<const ContourBank>> Create(
      std::vector<std::pair<fsm::Gesture, std::vector<cv::Point2f>>> outlines);
  // Reads the YAML file written by Write (diverlink-synth contour-bank);
  // errors name the file.
  static absl::StatusOr<std::shared_ptr<const ContourBank>> FromYaml(
      const std::string& text, const std::string& source);
  std::string ToYaml() const;

  struct Match {
    fsm::Gesture gesture = fsm::Gesture::kZero;
    double distance = 0;  // 0 = same shape.
  };
  // The closest reference to a contour's Hu moments.
  Match Closest(const std::array<double, 7>& hu_moments) const;

  int size() const { return static_cast<int>(references_.size()); }

 private:
  struct Reference {
    fsm::Gesture gesture;
    std::vector<cv::Point2f> outline;
    std::array<double, 7> hu;
  };
  explicit ContourBank(std::vector<Reference> references)
      : references_(std::move(references)) {}
  std::vector<Reference> references_;
};

// The bank shipped in models/hand-contours (outlines of the sim's hand
// model), compiled into the binary.
absl::StatusOr<std::shared_ptr<const ContourBank>> BuiltinContourBank();

struct HandRegionOptions {
  std::vector<HandColourRange>
      colours;  // Union of ranges; empty selects nothing.
  // Segmentation runs on the frame scaled by this factor (speed).
  double analysis_scale = 0.5;
  double blur_sigma = 1.2;  // Pixels of the analysed image.
  // Region area as a share of the frame.
  double min_area = 0.0002, max_area = 0.05;
  // Regions whose closest bank shape is farther than this are not hands.
  double max_shape_distance = 1.0;
  int max_regions = 4;  // The best-matching regions returned.
  // Outlier rejection against the last pair of hands (used when there is
  // one, never required): a region more than this many hand sizes from
  // every cached hand, or whose size differs from theirs by more than this
  // factor, is an outlier; outliers rank after every other region, so the
  // max_regions cut drops them when enough regions agree with the cache.
  double max_jump_hand_sizes = 3;
  double max_scale_change = 2.5;
  absl::Duration cache_lifetime = absl::Seconds(1);
};

struct HandRegion {
  cv::Rect2f box;                  // Frame pixels.
  std::vector<cv::Point> contour;  // Frame pixels.
  std::vector<cv::Point> hull;
  cv::Point2f hull_centre;
  // Convexity defects deeper than a tenth of the region's size (the gaps
  // between spread fingers), as cv::convexityDefects gives them (start,
  // end, farthest point indices into `contour`, depth x 256).
  std::vector<cv::Vec4i> defects;
  // Contour points of sharp convex curvature (fingertip candidates).
  std::vector<cv::Point> curvature_points;
  ContourBank::Match match;  // The closest reference shape.
  // Inconsistent with the cached hands (ranked after the consistent ones).
  bool outlier = false;
};

class HandRegionSelector {
 public:
  HandRegionSelector(HandRegionOptions options,
                     std::shared_ptr<const ContourBank> bank);

  // The candidate hand regions of a BGR8 frame, most hand-like first.
  // INVALID_ARGUMENT for an empty or non-BGR8 image.
  absl::StatusOr<std::vector<HandRegion>> Select(const cv::Mat& bgr,
                                                 absl::Time time);

  // Caches where the hands were found (after classification) for the
  // outlier rejection of the next frames; fewer than two hands leave the
  // cache as it is.
  void Remember(const std::vector<cv::Rect2f>& hands, absl::Time time);
  void Reset();

  const HandRegionOptions& options() const { return options_; }

 private:
  bool IsOutlier(const cv::Rect2f& box, absl::Time time) const;

  HandRegionOptions options_;
  std::shared_ptr<const ContourBank> bank_;
  std::vector<cv::Rect2f> cached_hands_;
  absl::Time cached_time_ = absl::InfinitePast();
  // Reused buffers.
  cv::Mat small_, blurred_, hsv_, mask_, range_mask_;
  std::vector<std::vector<cv::Point>> contours_;
};

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_HAND_REGIONS_H_
