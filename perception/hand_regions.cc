// SPDX-License-Identifier: Apache-2.0
#include "perception/hand_regions.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "opencv2/imgproc.hpp"

namespace diverlink::perception {
namespace {

struct NamedPreset {
  const char* name;
  std::vector<HandColourRange> ranges;
};

// The presets (docs/gestures.md gives their origin). Skin in air spans hue
// 0-25 (and the wrap near 179) for light to dark tones; under water skin
// keeps more red than the water, so its hue lies below the water's (ranges
// read from the sim's train split: pool hands 6-90 below the water's hue,
// reef 9-25).
const std::vector<NamedPreset>& Presets() {
  static const auto* presets = new std::vector<NamedPreset>{
      {"skin-air", {{0, 25, 40, 200, 60, 255}, {170, 179, 40, 200, 60, 255}}},
      {"skin-water", {{-95, -6, 40, 255, 40, 255, true}}},
      {"glove-black", {{0, 179, 0, 255, 0, 45}}},
      {"glove-blue", {{100, 130, 120, 255, 40, 255}}},
      {"glove-yellow", {{15, 45, 120, 255, 80, 255}}},
      {"glove-white", {{0, 179, 0, 50, 170, 255}}},
  };
  return *presets;
}

std::array<double, 7> HuMoments(const cv::Moments& m) {
  std::array<double, 7> hu;
  cv::HuMoments(m, hu.data());
  return hu;
}

// cv::matchShapes' CONTOURS_MATCH_I1 on precomputed Hu moments.
double ShapeDistance(const std::array<double, 7>& a,
                     const std::array<double, 7>& b) {
  constexpr double kEps = 1e-5;
  double distance = 0;
  for (int i = 0; i < 7; ++i) {
    const double ma = std::abs(a[i]), mb = std::abs(b[i]);
    if (ma <= kEps || mb <= kEps) continue;
    const double la = std::copysign(1.0, a[i]) * std::log10(ma);
    const double lb = std::copysign(1.0, b[i]) * std::log10(mb);
    distance += std::abs(1.0 / la - 1.0 / lb);
  }
  return distance;
}

// The water's hue: the most common hue of the frame (water fills most of an
// underwater frame; the diver a small part).
int WaterHue(const cv::Mat& hsv) {
  std::array<int, 180> histogram{};
  for (int y = 0; y < hsv.rows; y += 2) {
    const cv::Vec3b* row = hsv.ptr<cv::Vec3b>(y);
    for (int x = 0; x < hsv.cols; x += 2) ++histogram[row[x][0]];
  }
  return static_cast<int>(std::max_element(histogram.begin(), histogram.end()) -
                          histogram.begin());
}

void AddRange(const cv::Mat& hsv, const HandColourRange& r, int water_hue,
              cv::Mat& scratch, cv::Mat& mask) {
  auto add = [&](int hue_low, int hue_high) {
    cv::inRange(hsv, cv::Scalar(hue_low, r.sat_low, r.val_low),
                cv::Scalar(hue_high, r.sat_high, r.val_high), scratch);
    cv::bitwise_or(mask, scratch, mask);
  };
  int low = r.hue_low, high = r.hue_high;
  if (r.hue_relative_to_water) {
    low = std::max(0, water_hue + r.hue_low);
    high = std::min(179, water_hue + r.hue_high);
    if (low <= high) add(low, high);
  } else if (low <= high) {
    add(low, high);
  } else {
    add(low, 179);
    add(0, high);
  }
}

// Points where the contour turns sharply outwards (angle under 60 degrees
// over k neighbours) and that lie on the hull: fingertips, the thumb.
std::vector<cv::Point> CurvaturePoints(const std::vector<cv::Point>& contour,
                                       const cv::Point2f& centre) {
  std::vector<cv::Point> points;
  const int n = static_cast<int>(contour.size());
  const int k = std::max(3, n / 25);
  if (n < 2 * k + 1) return points;
  const double kCosLimit = 0.5;  // cos(60 degrees)
  int last = -n;
  for (int i = 0; i < n; ++i) {
    const cv::Point p = contour[i];
    const cv::Point2f a = contour[(i - k + n) % n] - p;
    const cv::Point2f b = contour[(i + k) % n] - p;
    const double norms = std::hypot(a.x, a.y) * std::hypot(b.x, b.y);
    if (norms <= 0) continue;
    const double cosine = (a.x * b.x + a.y * b.y) / norms;
    if (cosine < kCosLimit) continue;
    // Convex (pointing away from the centre), not a valley between fingers.
    const cv::Point2f mid = (a + b) * 0.5f;
    const cv::Point2f out = cv::Point2f(p) - centre;
    if (mid.x * out.x + mid.y * out.y > 0) continue;
    if (i - last < k) continue;  // One point per tip.
    points.push_back(p);
    last = i;
  }
  return points;
}

}  // namespace

absl::StatusOr<std::vector<HandColourRange>> HandColourPreset(
    absl::string_view name) {
  for (const NamedPreset& p : Presets()) {
    if (name == p.name) return p.ranges;
  }
  return absl::NotFoundError(absl::StrCat(
      "unknown hand colour preset \"", name,
      "\" (known: ", absl::StrJoin(HandColourPresetNames(), ", "), ")"));
}

absl::StatusOr<std::vector<HandColourRange>> HandColourPresets(
    absl::Span<const std::string> names) {
  std::vector<HandColourRange> ranges;
  for (const std::string& name : names) {
    auto preset = HandColourPreset(name);
    if (!preset.ok()) return preset.status();
    ranges.insert(ranges.end(), preset->begin(), preset->end());
  }
  return ranges;
}

std::vector<std::string> HandColourPresetNames() {
  std::vector<std::string> names;
  for (const NamedPreset& p : Presets()) names.emplace_back(p.name);
  return names;
}

absl::StatusOr<std::shared_ptr<const ContourBank>> ContourBank::Create(
    std::vector<std::pair<fsm::Gesture, std::vector<cv::Point2f>>> outlines) {
  std::vector<Reference> references;
  for (size_t i = 0; i < outlines.size(); ++i) {
    auto& [gesture, outline] = outlines[i];
    if (outline.size() < 5) {
      return absl::InvalidArgumentError(
          absl::StrCat("contour bank: outline ", i, " has ", outline.size(),
                       " points (needs at least 5)"));
    }
    const cv::Moments m = cv::moments(outline);
    if (m.m00 <= 1e-6) {
      return absl::InvalidArgumentError(
          absl::StrCat("contour bank: outline ", i, " encloses no area"));
    }
    references.push_back({gesture, std::move(outline), HuMoments(m)});
  }
  if (references.empty()) {
    return absl::InvalidArgumentError("contour bank: no outlines");
  }
  return std::shared_ptr<const ContourBank>(
      new ContourBank(std::move(references)));
}

absl::StatusOr<std::shared_ptr<const ContourBank>> ContourBank::FromYaml(
    const std::string& text, const std::string& source) {
  std::vector<std::pair<fsm::Gesture, std::vector<cv::Point2f>>> outlines;
  // OpenCV tells the format from the first line: skip a comment header.
  size_t start = 0;
  while (start < text.size() && text[start] == '#') {
    const size_t end = text.find('\n', start);
    start = end == std::string::npos ? text.size() : end + 1;
  }
  try {
    cv::FileStorage fs(text.substr(start), cv::FileStorage::READ |
                                               cv::FileStorage::MEMORY |
                                               cv::FileStorage::FORMAT_YAML);
    const cv::FileNode list = fs["outlines"];
    if (!list.isSeq()) {
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": needs a sequence \"outlines\""));
    }
    int index = 0;
    for (const cv::FileNode& node : list) {
      std::string name;
      node["gesture"] >> name;
      std::optional<fsm::Gesture> gesture = fsm::GestureFromName(name);
      if (!gesture) {
        return absl::InvalidArgumentError(absl::StrCat(
            source, ": outline ", index, ": unknown gesture \"", name, "\""));
      }
      std::vector<float> xy;
      node["points"] >> xy;
      if (xy.size() % 2 != 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            source, ": outline ", index, ": odd number of coordinates"));
      }
      std::vector<cv::Point2f> outline;
      for (size_t i = 0; i + 1 < xy.size(); i += 2) {
        outline.emplace_back(xy[i], xy[i + 1]);
      }
      outlines.emplace_back(*gesture, std::move(outline));
      ++index;
    }
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": not a contour bank: ", e.what()));
  }
  auto bank = Create(std::move(outlines));
  if (!bank.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": ", bank.status().message()));
  }
  return bank;
}

std::string ContourBank::ToYaml() const {
  cv::FileStorage fs(".yml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
  fs << "outlines"
     << "[";
  for (const Reference& r : references_) {
    std::vector<float> xy;
    for (const cv::Point2f& p : r.outline) {
      xy.push_back(p.x);
      xy.push_back(p.y);
    }
    fs << "{"
       << "gesture" << std::string(fsm::GestureName(r.gesture)) << "points"
       << xy << "}";
  }
  fs << "]";
  return fs.releaseAndGetString();
}

ContourBank::Match ContourBank::Closest(
    const std::array<double, 7>& hu_moments) const {
  Match best{references_.front().gesture,
             ShapeDistance(hu_moments, references_.front().hu)};
  for (const Reference& r : references_) {
    const double d = ShapeDistance(hu_moments, r.hu);
    if (d < best.distance) best = {r.gesture, d};
  }
  return best;
}

HandRegionSelector::HandRegionSelector(HandRegionOptions options,
                                       std::shared_ptr<const ContourBank> bank)
    : options_(std::move(options)), bank_(std::move(bank)) {}

absl::StatusOr<std::vector<HandRegion>> HandRegionSelector::Select(
    const cv::Mat& bgr, absl::Time time) {
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    return absl::InvalidArgumentError(
        "hand regions: needs a non-empty BGR8 image");
  }
  const double scale = options_.analysis_scale;
  cv::resize(bgr, small_, cv::Size(), scale, scale, cv::INTER_AREA);
  cv::GaussianBlur(small_, blurred_, cv::Size(), options_.blur_sigma);
  cv::cvtColor(blurred_, hsv_, cv::COLOR_BGR2HSV);
  mask_.create(hsv_.size(), CV_8U);
  mask_.setTo(0);
  const int water_hue = WaterHue(hsv_);
  for (const HandColourRange& r : options_.colours) {
    AddRange(hsv_, r, water_hue, range_mask_, mask_);
  }
  // Close pinholes and one-pixel cracks (opening would cut thin fingers).
  static const cv::Mat kKernel =
      cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(3, 3));
  cv::morphologyEx(mask_, mask_, cv::MORPH_CLOSE, kKernel);
  cv::findContours(mask_, contours_, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);

  const double frame_area = static_cast<double>(bgr.cols) * bgr.rows;
  const float to_frame = static_cast<float>(1.0 / scale);
  std::vector<HandRegion> regions;
  for (std::vector<cv::Point>& contour : contours_) {
    const cv::Moments m = cv::moments(contour);
    const double area = m.m00 / (scale * scale);
    if (area < options_.min_area * frame_area ||
        area > options_.max_area * frame_area) {
      continue;
    }
    const ContourBank::Match match = bank_->Closest(HuMoments(m));
    if (match.distance > options_.max_shape_distance) continue;
    HandRegion region;
    for (cv::Point& p : contour) {
      region.contour.emplace_back(cvRound(p.x * to_frame),
                                  cvRound(p.y * to_frame));
    }
    const cv::Rect r = cv::boundingRect(region.contour);
    region.box = cv::Rect2f(r) & cv::Rect2f(0, 0, bgr.cols, bgr.rows);
    region.outlier = IsOutlier(region.box, time);
    std::vector<int> hull_indices;
    cv::convexHull(region.contour, hull_indices);
    for (int i : hull_indices) region.hull.push_back(region.contour[i]);
    const cv::Moments hull_moments = cv::moments(region.hull);
    region.hull_centre =
        hull_moments.m00 > 0
            ? cv::Point2f(hull_moments.m10 / hull_moments.m00,
                          hull_moments.m01 / hull_moments.m00)
            : cv::Point2f(r.x + r.width / 2.0f, r.y + r.height / 2.0f);
    if (hull_indices.size() >= 3 && region.contour.size() >= 4) {
      std::vector<cv::Vec4i> defects;
      try {
        cv::convexityDefects(region.contour, hull_indices, defects);
      } catch (const cv::Exception&) {
        defects.clear();  // Self-intersecting contours have none to offer.
      }
      const float min_depth = 0.1f * std::max(r.width, r.height) * 256;
      for (const cv::Vec4i& d : defects) {
        if (d[3] >= min_depth) region.defects.push_back(d);
      }
    }
    region.curvature_points =
        CurvaturePoints(region.contour, region.hull_centre);
    region.match = match;
    regions.push_back(std::move(region));
  }
  // Regions that agree with the cached hands come first, then the rest by
  // shape; the max_regions cut rejects outliers only when enough regions
  // agree. A hard rejection would lock onto a cached mistake (or lose hands
  // that moved) for the cache's whole lifetime.
  std::sort(regions.begin(), regions.end(),
            [](const HandRegion& a, const HandRegion& b) {
              if (a.outlier != b.outlier) return b.outlier;
              return a.match.distance < b.match.distance;
            });
  if (static_cast<int>(regions.size()) > options_.max_regions) {
    regions.resize(options_.max_regions);
  }
  return regions;
}

bool HandRegionSelector::IsOutlier(const cv::Rect2f& box,
                                   absl::Time time) const {
  if (cached_hands_.empty() || time - cached_time_ > options_.cache_lifetime) {
    return false;
  }
  const cv::Point2f centre(box.x + box.width / 2, box.y + box.height / 2);
  const float size = std::max(box.width, box.height);
  for (const cv::Rect2f& hand : cached_hands_) {
    const float hand_size = std::max(hand.width, hand.height);
    const cv::Point2f hand_centre(hand.x + hand.width / 2,
                                  hand.y + hand.height / 2);
    const float ratio = size / std::max(hand_size, 1.0f);
    const bool similar_size = ratio <= options_.max_scale_change &&
                              ratio >= 1 / options_.max_scale_change;
    const float jump =
        std::hypot(centre.x - hand_centre.x, centre.y - hand_centre.y);
    if (similar_size && jump <= options_.max_jump_hand_sizes * hand_size) {
      return false;
    }
  }
  return true;
}

void HandRegionSelector::Remember(const std::vector<cv::Rect2f>& hands,
                                  absl::Time time) {
  // Only a pair of hands is a sighting worth trusting; keep the last one
  // until it expires.
  if (hands.size() < 2) return;
  cached_hands_ = hands;
  cached_time_ = time;
}

void HandRegionSelector::Reset() {
  cached_hands_.clear();
  cached_time_ = absl::InfinitePast();
}

}  // namespace diverlink::perception
