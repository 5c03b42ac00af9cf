// SPDX-License-Identifier: Apache-2.0
//
// The crop classifier: CropSquare's rule (the same numbers as
// training/tests/training_test.py's crop test), the shipped gesture CNN and
// the training smoke run's export give PyTorch's probabilities through
// Classify (the path the server uses), and bad boxes, images and models are
// refused with nothing changed.

#include "perception/onnx_classifier.h"

#include <filesystem>
#include <numeric>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/core.hpp"
#include "opencv2/imgproc.hpp"
#include "perception/builtin_models.h"
#include "perception/onnx_detector.h"

namespace diverlink::perception {
namespace {

using ::testing::HasSubstr;

const char kShippedDir[] = DIVERLINK_SOURCE_DIR "/models/gesture-cnn";

// A 20 x 10 image whose pixel (x, y) is (x, y, 7): every pixel tells where
// it came from.
cv::Mat Coordinates() {
  cv::Mat image(10, 20, CV_8UC3);
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      image.at<cv::Vec3b>(y, x) = cv::Vec3b(x, y, 7);
    }
  }
  return image;
}

TEST(CropSquareTest, InsideTheImageIsACopyOfTheSquare) {
  const cv::Mat image = Coordinates();
  cv::Mat crop;
  // Box 4 x 2 at (2, 3), centre (4, 4); side round(1.5 x 4) = 6, corner
  // floor(4 - 3 + 0.5) = 1.
  ASSERT_TRUE(CropSquare(image, cv::Rect2f(2, 3, 4, 2), 1.5f, crop).ok());
  ASSERT_EQ(crop.size(), cv::Size(6, 6));
  EXPECT_EQ(crop.at<cv::Vec3b>(0, 0), cv::Vec3b(1, 1, 7));
  EXPECT_EQ(crop.at<cv::Vec3b>(5, 5), cv::Vec3b(6, 6, 7));
  // A fractional box: 3.4 x 5 at (10.3, 2.2), centre (12, 4.7); side
  // round(1.25 x 5) = 6 (6.25), corner (floor(9.5), floor(2.2)) = (9, 2).
  ASSERT_TRUE(
      CropSquare(image, cv::Rect2f(10.3f, 2.2f, 3.4f, 5), 1.25f, crop).ok());
  ASSERT_EQ(crop.size(), cv::Size(6, 6));
  EXPECT_EQ(crop.at<cv::Vec3b>(0, 0), cv::Vec3b(9, 2, 7));
}

TEST(CropSquareTest, OutsideTheFrameRepeatsTheBorder) {
  const cv::Mat image = Coordinates();
  cv::Mat crop;
  // Box 4 x 4 at (-3, -3), centre (-1, -1); side 8, corner floor(-4.5) = -5:
  // rows and columns 0-4 repeat the image's first row and column.
  ASSERT_TRUE(CropSquare(image, cv::Rect2f(-3, -3, 4, 4), 2.0f, crop).ok());
  ASSERT_EQ(crop.size(), cv::Size(8, 8));
  EXPECT_EQ(crop.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 7));
  EXPECT_EQ(crop.at<cv::Vec3b>(4, 7), cv::Vec3b(2, 0, 7));
  EXPECT_EQ(crop.at<cv::Vec3b>(7, 7), cv::Vec3b(2, 2, 7));
  // The bottom-right corner: box (18, 8, 4, 4), centre (20, 10), side 4,
  // corner (18, 8); columns 20-21 and rows 10-11 repeat 19 and 9.
  ASSERT_TRUE(CropSquare(image, cv::Rect2f(18, 8, 4, 4), 1.0f, crop).ok());
  EXPECT_EQ(crop.at<cv::Vec3b>(3, 3), cv::Vec3b(19, 9, 7));
  EXPECT_EQ(crop.at<cv::Vec3b>(0, 0), cv::Vec3b(18, 8, 7));
}

TEST(CropSquareTest, BadBoxesAreRefusedAndTheCropKept) {
  const cv::Mat image = Coordinates();
  cv::Mat crop(3, 3, CV_8UC3, cv::Scalar(1, 2, 3));
  const cv::Mat before = crop.clone();
  struct Case {
    cv::Rect2f box;
    float scale;
    const char* message;
  };
  for (const Case& c : {
           Case{{5, 5, 0, 4}, 1.25f, "has no area"},
           Case{{5, 5, 4, -1}, 1.25f, "has no area"},
           Case{{5, 5, NAN, 4}, 1.25f, "has no area"},
           Case{{5, 5, 4, 4}, 0.0f, "crop_scale must be positive"},
           Case{{100, 100, 4, 4}, 1.25f, "outside the 20x10 image"},
           Case{{-30, 2, 4, 4}, 1.25f, "outside the 20x10 image"},
           Case{{1e30f, 2, 4, 4}, 1.25f, "outside the 20x10 image"},
           Case{{0, 0, 1e9f, 4}, 1.25f, "too large"},
       }) {
    absl::Status s = CropSquare(image, c.box, c.scale, crop);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.message;
    EXPECT_THAT(s.message(), HasSubstr(c.message));
    EXPECT_EQ(cv::norm(crop, before, cv::NORM_INF), 0) << c.message;
  }
  EXPECT_FALSE(CropSquare(cv::Mat(), cv::Rect2f(0, 0, 2, 2), 1, crop).ok());
}

// The largest difference between Classify's probabilities on the reference
// image and PyTorch's (training/train_gesture.py writes both). The image is
// already the network's input size: a box whose square is exactly the image
// makes the crop and the resize keep it as it is.
double MaxDifferenceFromReference(
    const std::shared_ptr<const LoadedDetectorModel>& model,
    const std::string& reference) {
  absl::StatusOr<std::unique_ptr<OnnxClassifier>> classifier =
      OnnxClassifier::Create(model);
  EXPECT_TRUE(classifier.ok()) << classifier.status();
  if (!classifier.ok()) return INFINITY;
  cv::FileStorage fs(reference, cv::FileStorage::READ);
  EXPECT_TRUE(fs.isOpened()) << reference;
  cv::Mat rgb, bgr, expected;
  fs["image_rgb"] >> rgb;
  fs["output0"] >> expected;
  const DetectorModel& d = model->description;
  EXPECT_EQ(rgb.cols, d.input_width());
  EXPECT_EQ(rgb.rows, d.input_height());
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  const float side = static_cast<float>(rgb.cols) / d.crop_scale();
  const cv::Rect2f box(rgb.cols / 2.0f - side / 2, rgb.rows / 2.0f - side / 2,
                       side, side);
  std::vector<float> probabilities;
  absl::Status s = (*classifier)->Classify(bgr, box, probabilities);
  EXPECT_TRUE(s.ok()) << s;
  EXPECT_EQ(probabilities.size(), expected.total());
  EXPECT_EQ(probabilities.size(), static_cast<size_t>(d.class_names_size()));
  if (probabilities.size() != expected.total()) return INFINITY;
  EXPECT_NEAR(std::accumulate(probabilities.begin(), probabilities.end(), 0.0),
              1.0, 1e-5);
  return cv::norm(cv::Mat(probabilities).reshape(1, 1), expected, cv::NORM_INF);
}

TEST(OnnxClassifierTest, ShippedModelMatchesPyTorch) {
  // The server's path: the model compiled into the binary.
  auto builtin = LoadBuiltinDetectorModel(kDefaultGestureModel);
  ASSERT_TRUE(builtin.ok()) << builtin.status();
  EXPECT_LE(MaxDifferenceFromReference(
                *builtin, std::string(kShippedDir) + "/reference.yml"),
            1e-4);
}

TEST(OnnxClassifierTest, ShippedModelIsCompiledInUnchanged) {
  auto builtin = LoadBuiltinDetectorModel(kDefaultGestureModel);
  ASSERT_TRUE(builtin.ok()) << builtin.status();
  EXPECT_EQ((*builtin)->source, "builtin:gesture-cnn");
  auto files = LoadDetectorModel(std::string(kShippedDir) + "/model.textproto");
  ASSERT_TRUE(files.ok()) << files.status();
  EXPECT_EQ((*builtin)->onnx, (*files)->onnx);
  EXPECT_EQ((*builtin)->description.DebugString(),
            (*files)->description.DebugString());
  const DetectorModel& d = (*builtin)->description;
  EXPECT_EQ(d.layout(), OUTPUT_LAYOUT_CLASSIFIER);
  EXPECT_EQ(d.input_width(), 32);
  EXPECT_EQ(d.input_height(), 32);
  EXPECT_GT(d.crop_scale(), 0);
  EXPECT_THAT(
      std::vector<std::string>(d.class_names().begin(), d.class_names().end()),
      ::testing::ElementsAre("zero", "one", "two", "three", "four", "five",
                             "left", "right", "pic", "ok"));
  EXPECT_THAT(BuiltinModelNames(),
              ::testing::ElementsAre("diver-compact", "gesture-cnn",
                                     "gesture-detector"));
}

// The mirrored view of a box is the as-seen view of the mirror image's box.
// The reference image is the network's input: the box's square is the
// whole image, so mirroring the image mirrors the crop exactly.
TEST(OnnxClassifierTest, TheMirroredViewReadsTheMirrorImage) {
  auto model = LoadBuiltinDetectorModel(kDefaultGestureModel);
  ASSERT_TRUE(model.ok()) << model.status();
  auto classifier = OnnxClassifier::Create(*model);
  ASSERT_TRUE(classifier.ok()) << classifier.status();
  cv::FileStorage fs(std::string(kShippedDir) + "/reference.yml",
                     cv::FileStorage::READ);
  ASSERT_TRUE(fs.isOpened());
  cv::Mat rgb, bgr, mirror_image;
  fs["image_rgb"] >> rgb;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  cv::flip(bgr, mirror_image, 1);
  const float side =
      static_cast<float>(bgr.cols) / (*model)->description.crop_scale();
  const cv::Rect2f box(bgr.cols / 2.0f - side / 2, bgr.rows / 2.0f - side / 2,
                       side, side);
  std::vector<float> seen, mirrored, of_mirror_image;
  ASSERT_TRUE((*classifier)->Classify(bgr, box, seen).ok());
  ASSERT_TRUE(
      (*classifier)->Classify(bgr, box, mirrored, CropView::kMirrored).ok());
  ASSERT_TRUE((*classifier)->Classify(mirror_image, box, of_mirror_image).ok());
  EXPECT_EQ(mirrored, of_mirror_image);
  // The network is not mirror-invariant on this image, so the two views
  // differ and the comparison above tells them apart.
  EXPECT_GT(cv::norm(cv::Mat(seen), cv::Mat(mirrored), cv::NORM_INF), 1e-6);
}

TEST(OnnxClassifierTest, SmokeExportMatchesPyTorch) {
  const std::string dir =
      std::string(DIVERLINK_BINARY_DIR) + "/training-smoke/gesture";
  if (!std::filesystem::exists(dir + "/model.textproto"))
    GTEST_SKIP() << "no smoke-run export at " << dir;
  auto model = LoadDetectorModel(dir + "/model.textproto");
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_LE(MaxDifferenceFromReference(*model, dir + "/reference.yml"), 1e-4);
}

TEST(OnnxClassifierTest, BadInputsAreRefusedAndNothingChanges) {
  auto model = LoadBuiltinDetectorModel(kDefaultGestureModel);
  ASSERT_TRUE(model.ok()) << model.status();
  auto classifier = OnnxClassifier::Create(*model);
  ASSERT_TRUE(classifier.ok()) << classifier.status();
  const cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(120, 90, 40));
  std::vector<float> probabilities = {0.5f, 0.25f};
  const std::vector<float> before = probabilities;
  struct Case {
    cv::Mat image;
    cv::Rect2f box;
    const char* message;
  };
  for (const Case& c : {
           Case{frame, {100, 100, 0, 0}, "has no area"},
           Case{frame, {700, 100, 30, 30}, "outside the 640x480 image"},
           Case{frame, {-100, -100, 30, 30}, "outside the 640x480 image"},
           Case{cv::Mat(), {0, 0, 10, 10}, "needs a BGR8 image"},
           Case{cv::Mat(480, 640, CV_8UC1, cv::Scalar(0)),
                {0, 0, 10, 10},
                "needs a BGR8 image"},
       }) {
    absl::Status s = (*classifier)->Classify(c.image, c.box, probabilities);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.message;
    EXPECT_THAT(s.message(), HasSubstr(c.message));
    EXPECT_THAT(s.message(), HasSubstr("gesture-cnn"));
    EXPECT_EQ(probabilities, before) << c.message;
  }
  // A box cut by the frame's edge is fine: the border is repeated.
  ASSERT_TRUE(
      (*classifier)->Classify(frame, {630, 470, 30, 30}, probabilities).ok());
  EXPECT_EQ(probabilities.size(), 10u);
}

TEST(OnnxClassifierTest, DetectorsAndClassifiersAreNotInterchangeable) {
  auto diver = LoadBuiltinDetectorModel(kDefaultDiverModel);
  ASSERT_TRUE(diver.ok()) << diver.status();
  auto classifier = OnnxClassifier::Create(*diver);
  EXPECT_EQ(classifier.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(classifier.status().message(),
              HasSubstr("builtin:diver-compact: is a detector "
                        "(OUTPUT_LAYOUT_CENTER_GRID), not a crop classifier"));

  auto gesture = LoadBuiltinDetectorModel(kDefaultGestureModel);
  ASSERT_TRUE(gesture.ok()) << gesture.status();
  auto detector = OnnxDetector::Create(*gesture);
  EXPECT_EQ(detector.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(detector.status().message(),
              HasSubstr("builtin:gesture-cnn: is a crop classifier"));
}

TEST(OnnxClassifierTest, DescriptionsAreChecked) {
  auto gesture = LoadBuiltinDetectorModel(kDefaultGestureModel);
  ASSERT_TRUE(gesture.ok()) << gesture.status();
  const std::vector<uchar>& onnx = (*gesture)->onnx;
  struct Case {
    void (*edit)(DetectorModel&);
    const char* message;
  };
  for (const Case& c : {
           Case{[](DetectorModel& d) { d.set_crop_scale(0); },
                "crop_scale: a classifier needs a positive crop_scale"},
           Case{[](DetectorModel& d) { d.set_crop_scale(-1); },
                "crop_scale: a classifier needs a positive crop_scale"},
           Case{[](DetectorModel& d) { d.clear_class_names(); },
                "class_names: missing"},
           Case{[](DetectorModel& d) { d.add_class_names("extra"); },
                "class_names: 11 names, the network's output "
                "\"probabilities\" has 10 values"},
           Case{[](DetectorModel& d) { d.add_output_names("second"); },
                "output_names: OUTPUT_LAYOUT_CLASSIFIER reads 1 outputs"},
       }) {
    DetectorModel d = (*gesture)->description;
    c.edit(d);
    auto model = MakeDetectorModel(d, "edited", onnx);
    EXPECT_EQ(model.status().code(), absl::StatusCode::kInvalidArgument)
        << c.message;
    EXPECT_THAT(model.status().message(), HasSubstr(c.message));
  }
  // A classifier's class names need no "diver" or "robot"; a detector's
  // description may not carry a crop_scale.
  auto diver = LoadBuiltinDetectorModel(kDefaultDiverModel);
  ASSERT_TRUE(diver.ok()) << diver.status();
  DetectorModel d = (*diver)->description;
  d.set_crop_scale(1.5f);
  EXPECT_THAT(ValidateDetectorModel(d).message(),
              HasSubstr("crop_scale: only a classifier"));
}

}  // namespace
}  // namespace diverlink::perception
