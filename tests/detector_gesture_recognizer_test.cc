// SPDX-License-Identifier: Apache-2.0
//
// Pipeline B: a detector whose classes are gestures, through the generic
// ONNX adapter. The model is training_test's SSD layout example (hand-set
// weights: a white cell of an 8 x 6 grid is its class 1, a yellow one its
// class 2) with its classes renamed to gestures, so the test checks the
// path from network outputs to the diver's hands, not a trained model.

#include "perception/detector_gesture_recognizer.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgproc.hpp"
#include "perception/builtin_models.h"
#include "perception/gesture_classifier.h"

namespace diverlink::perception {
namespace {

using ::testing::HasSubstr;

const std::string kSsdExample =
    std::string(DIVERLINK_BINARY_DIR) + "/training-smoke/ssd";

class DetectorGestureRecognizerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::exists(kSsdExample + "/model.onnx"))
      GTEST_SKIP() << "no layout example at " << kSsdExample;
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ("gesture-detector-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_);
    std::filesystem::copy_file(
        kSsdExample + "/model.onnx", dir_ / "model.onnx",
        std::filesystem::copy_options::overwrite_existing);
    std::ifstream in(kSsdExample + "/model.textproto");
    example_.assign(std::istreambuf_iterator<char>(in), {});
  }
  void TearDown() override {
    if (!dir_.empty()) std::filesystem::remove_all(dir_);
  }

  // The example with its classes "background", "diver", "robot" renamed.
  absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> Load(
      const std::string& class1, const std::string& class2) {
    std::string text = example_;
    for (const auto& [from, to] :
         {std::pair<std::string, std::string>{"\"diver\"", class1},
          {"\"robot\"", class2}}) {
      const size_t at = text.find(from);
      EXPECT_NE(at, std::string::npos);
      text.replace(at, from.size(), "\"" + to + "\"");
    }
    const std::string path = (dir_ / "model.textproto").string();
    std::ofstream(path) << text;
    return LoadDetectorModel(path);
  }

  std::filesystem::path dir_;
  std::string example_;
};

TEST_F(DetectorGestureRecognizerTest, FindsTwoHandsAndNamesTheirSides) {
  auto model = Load("five", "ok");
  ASSERT_TRUE(model.ok()) << model.status();
  auto recognizer = DetectorGestureRecognizer::Create({}, *model);
  ASSERT_TRUE(recognizer.ok()) << recognizer.status();

  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(20, 20, 20));
  auto hands = (*recognizer)->Recognize(frame, absl::Now());
  ASSERT_TRUE(hands.ok()) << hands.status();
  EXPECT_TRUE(hands->empty());

  // A "five" on the image's left (the diver's right hand) and an "ok" on
  // its right (the diver's left), each cell-sized (see onnx_detector_test).
  cv::rectangle(frame, cv::Rect(88, 168, 80, 80), cv::Scalar(255, 255, 255),
                cv::FILLED);
  cv::rectangle(frame, cv::Rect(488, 168, 80, 80), cv::Scalar(0, 230, 255),
                cv::FILLED);
  hands = (*recognizer)->Recognize(frame, absl::Now());
  ASSERT_TRUE(hands.ok()) << hands.status();
  ASSERT_EQ(hands->size(), 2u);
  std::optional<fsm::GesturePair> token = TokenOf(*hands);
  ASSERT_TRUE(token.has_value());
  EXPECT_EQ(token->left, fsm::Gesture::kOk);
  EXPECT_EQ(token->right, fsm::Gesture::kFive);
  for (const HandDetection& h : *hands) {
    EXPECT_GT(h.confidence, 0.8f);
    EXPECT_NEAR(h.box.x, h.side == HandSide::kLeft ? 480 : 80, 1e-3);
  }
}

TEST_F(DetectorGestureRecognizerTest, TwoHandsOfOneClassNeedTheGap) {
  auto model = Load("five", "background");  // Only white cells count.
  ASSERT_TRUE(model.ok()) << model.status();
  auto recognizer = DetectorGestureRecognizer::Create({}, *model);
  ASSERT_TRUE(recognizer.ok()) << recognizer.status();
  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(20, 20, 20));
  // Two white cells side by side: 80 px apart, above 50/800 x 640 = 40.
  cv::rectangle(frame, cv::Rect(240, 160, 160, 80), cv::Scalar::all(255),
                cv::FILLED);
  auto hands = (*recognizer)->Recognize(frame, absl::Now());
  ASSERT_TRUE(hands.ok()) << hands.status();
  ASSERT_EQ(hands->size(), 2u);
  // With a gap wider than the frame they are one hand.
  DetectorGestureOptions wide;
  wide.min_same_class_gap = 2;
  recognizer = DetectorGestureRecognizer::Create(wide, *model);
  ASSERT_TRUE(recognizer.ok()) << recognizer.status();
  hands = (*recognizer)->Recognize(frame, absl::Now());
  ASSERT_TRUE(hands.ok()) << hands.status();
  EXPECT_EQ(hands->size(), 1u);
}

TEST_F(DetectorGestureRecognizerTest, RefusesModelsWithoutGesturesOrOfCrops) {
  auto divers = Load("diver", "robot");
  ASSERT_TRUE(divers.ok()) << divers.status();
  auto refused = DetectorGestureRecognizer::Create({}, *divers);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(), HasSubstr("none is a gesture"));
  EXPECT_THAT(refused.status().message(), HasSubstr("model.textproto"));

  auto classifier = LoadBuiltinDetectorModel(kDefaultGestureModel);
  ASSERT_TRUE(classifier.ok()) << classifier.status();
  refused = DetectorGestureRecognizer::Create({}, *classifier);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(), HasSubstr("crop classifier"));
  EXPECT_THAT(refused.status().message(), HasSubstr("builtin:gesture-cnn"));
}

// With the 32x32 CNN re-reading each box: the detector's boxes, the CNN's
// gestures, and confidences that are the product of both.
TEST_F(DetectorGestureRecognizerTest, ClassifierRereadsEachDetectedHand) {
  auto model = Load("five", "ok");
  ASSERT_TRUE(model.ok()) << model.status();
  auto cnn = LoadBuiltinDetectorModel(kDefaultGestureModel);
  ASSERT_TRUE(cnn.ok()) << cnn.status();
  auto detector_only = DetectorGestureRecognizer::Create({}, *model);
  ASSERT_TRUE(detector_only.ok()) << detector_only.status();
  auto reread = DetectorGestureRecognizer::Create({}, *model, *cnn);
  ASSERT_TRUE(reread.ok()) << reread.status();
  ASSERT_NE((*reread)->classifier_model(), nullptr);
  EXPECT_EQ((*reread)->classifier_model()->source, "builtin:gesture-cnn");
  EXPECT_EQ((*detector_only)->classifier_model(), nullptr);
  auto classifier = GestureClassifier::Create(*cnn);
  ASSERT_TRUE(classifier.ok()) << classifier.status();
  // With the CNN naming the hands, the detector scores them by all their
  // gesture classes together.
  std::vector<bool> gestures((*model)->description.class_names_size(), false);
  for (int k = 0; k < (*model)->description.class_names_size(); ++k) {
    gestures[k] =
        fsm::GestureFromName((*model)->description.class_names(k)).has_value();
  }
  auto any_class = OnnxBoxDetector::Create(*model, gestures, true);
  ASSERT_TRUE(any_class.ok()) << any_class.status();

  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(20, 20, 20));
  cv::rectangle(frame, cv::Rect(88, 168, 80, 80), cv::Scalar(255, 255, 255),
                cv::FILLED);
  cv::rectangle(frame, cv::Rect(488, 168, 80, 80), cv::Scalar(0, 230, 255),
                cv::FILLED);
  // A dark notch on each square's left makes its mirror image another
  // picture, so the two readings of a box differ.
  for (int x : {92, 492}) {
    cv::rectangle(frame, cv::Rect(x, 180, 14, 40), cv::Scalar(60, 60, 60),
                  cv::FILLED);
  }
  DetectorGestureOptions as_seen;
  as_seen.reading = HandReading::kAsSeen;
  auto reread_as_seen =
      DetectorGestureRecognizer::Create(as_seen, *model, *cnn);
  ASSERT_TRUE(reread_as_seen.ok()) << reread_as_seen.status();
  auto hands_as_seen = (*reread_as_seen)->Recognize(frame, absl::Now());
  ASSERT_TRUE(hands_as_seen.ok()) << hands_as_seen.status();
  ASSERT_EQ(hands_as_seen->size(), 2u);
  auto found = (*detector_only)->Recognize(frame, absl::Now());
  ASSERT_TRUE(found.ok()) << found.status();
  auto hands = (*reread)->Recognize(frame, absl::Now());
  ASSERT_TRUE(hands.ok()) << hands.status();
  auto scored = any_class->Detect(frame);
  ASSERT_TRUE(scored.ok()) << scored.status();
  ASSERT_EQ(hands->size(), 2u);
  ASSERT_EQ(found->size(), 2u);
  for (const HandDetection& h : *hands) {
    const auto same_side =
        std::find_if(found->begin(), found->end(),
                     [&](const HandDetection& f) { return f.side == h.side; });
    ASSERT_NE(same_side, found->end());
    EXPECT_EQ(h.box, same_side->box);
    const auto same_box =
        std::find_if(scored->begin(), scored->end(),
                     [&](const ClassDetection& d) { return d.box == h.box; });
    ASSERT_NE(same_box, scored->end());
    EXPECT_GE(same_box->confidence, same_side->confidence);
    // By default each box is read mirrored as well.
    auto cnn_reading =
        (*classifier)->Classify(frame, h.box, HandReading::kWithMirror);
    ASSERT_TRUE(cnn_reading.ok()) << cnn_reading.status();
    EXPECT_EQ(h.gesture, cnn_reading->gesture);
    EXPECT_FLOAT_EQ(h.confidence,
                    same_box->confidence * cnn_reading->confidence);
    const auto seen =
        std::find_if(hands_as_seen->begin(), hands_as_seen->end(),
                     [&](const HandDetection& s) { return s.side == h.side; });
    ASSERT_NE(seen, hands_as_seen->end());
    auto seen_reading =
        (*classifier)->Classify(frame, h.box, HandReading::kAsSeen);
    ASSERT_TRUE(seen_reading.ok()) << seen_reading.status();
    EXPECT_EQ(seen->gesture, seen_reading->gesture);
    EXPECT_FLOAT_EQ(seen->confidence,
                    same_box->confidence * seen_reading->confidence);
    EXPECT_NE(seen_reading->confidence, cnn_reading->confidence);
  }
}

TEST_F(DetectorGestureRecognizerTest, RefusesAClassifierThatIsNotOfGestures) {
  auto model = Load("five", "ok");
  ASSERT_TRUE(model.ok()) << model.status();
  // A detector, not a ten-gesture crop classifier.
  auto refused = DetectorGestureRecognizer::Create({}, *model, *model);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(),
              HasSubstr("class_names must be the ten gestures"));
  EXPECT_THAT(refused.status().message(), HasSubstr("model.textproto"));
}

// training_test's one-step export of the real architecture (the centre
// grid over ten gesture classes, train_diver.py --classes=gestures): an
// untrained network, so only the path is checked.
TEST(DetectorGestureRecognizerSmokeTest, TrainedArchitectureRuns) {
  const std::string dir =
      std::string(DIVERLINK_BINARY_DIR) + "/training-smoke/gesture-detector";
  if (!std::filesystem::exists(dir + "/model.textproto"))
    GTEST_SKIP() << "no smoke-run export at " << dir;
  auto model = LoadDetectorModel(dir + "/model.textproto");
  ASSERT_TRUE(model.ok()) << model.status();
  auto recognizer = DetectorGestureRecognizer::Create({}, *model);
  ASSERT_TRUE(recognizer.ok()) << recognizer.status();
  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(140, 110, 40));
  cv::circle(frame, cv::Point(250, 200), 20, cv::Scalar(120, 150, 200),
             cv::FILLED);
  auto hands = (*recognizer)->Recognize(frame, absl::Now());
  ASSERT_TRUE(hands.ok()) << hands.status();
  EXPECT_LE(hands->size(), 2u);
}

}  // namespace
}  // namespace diverlink::perception
