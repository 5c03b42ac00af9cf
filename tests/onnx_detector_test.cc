// SPDX-License-Identifier: Apache-2.0
//
// The ONNX detectors: model descriptions are checked field by field, every
// output layout decodes hand-made tensors right, and exported networks give
// PyTorch's outputs through cv::dnn (the shipped model, and the paper and
// compact architectures exported by training_test's smoke run).

#include "perception/onnx_detector.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/core.hpp"
#include "opencv2/imgproc.hpp"
#include "perception/builtin_models.h"
#include "perception/onnx_network.h"

namespace diverlink::perception {
namespace {

using ::testing::HasSubstr;

const std::string kShippedModel =
    std::string(DIVERLINK_SOURCE_DIR) + "/models/diver-compact/model.textproto";

// The largest absolute difference between the network's outputs on the
// reference image and PyTorch's, written by training/train_diver.py (diver
// and gesture detectors alike).
double MaxDifferenceFromReference(const std::string& model_dir) {
  absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> model =
      LoadDetectorModel(model_dir + "/model.textproto");
  EXPECT_TRUE(model.ok()) << model.status();
  if (!model.ok()) return INFINITY;
  // Any detector's classes (divers, gestures): the raw outputs are compared.
  absl::StatusOr<OnnxBoxDetector> detector = OnnxBoxDetector::Create(
      *model,
      std::vector<bool>((*model)->description.class_names_size(), true));
  EXPECT_TRUE(detector.ok()) << detector.status();
  if (!detector.ok()) return INFINITY;
  cv::FileStorage fs(model_dir + "/reference.yml", cv::FileStorage::READ);
  EXPECT_TRUE(fs.isOpened());
  cv::Mat rgb, bgr;
  fs["image_rgb"] >> rgb;
  // The reference image is already at the input size, so the detector's
  // resize keeps it as it is.
  EXPECT_EQ(rgb.cols, (*model)->description.input_width());
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  absl::StatusOr<std::vector<cv::Mat>> outputs = detector->Forward(bgr);
  EXPECT_TRUE(outputs.ok()) << outputs.status();
  const int n = static_cast<int>(fs["num_outputs"]);
  EXPECT_EQ(outputs->size(), static_cast<size_t>(n));
  double worst = 0;
  for (int i = 0; i < n && i < static_cast<int>(outputs->size()); ++i) {
    cv::Mat expected, shape;
    fs["output" + std::to_string(i)] >> expected;
    fs["shape" + std::to_string(i)] >> shape;
    const cv::Mat& got = (*outputs)[i];
    EXPECT_EQ(got.total(), expected.total()) << "output " << i;
    for (int d = 0; d < shape.cols && d < got.dims; ++d)
      EXPECT_EQ(got.size[d], shape.at<int>(0, d)) << "output " << i;
    if (got.total() != expected.total()) return INFINITY;
    worst =
        std::max(worst, cv::norm(got.reshape(1, 1), expected, cv::NORM_INF));
  }
  return worst;
}

TEST(OnnxDetectorTest, ShippedModelMatchesPyTorch) {
  EXPECT_LE(
      MaxDifferenceFromReference(DIVERLINK_SOURCE_DIR "/models/diver-compact"),
      1e-4);
}

// Pipeline B's shipped gesture detector (train_diver.py --classes=gestures),
// compiled in unchanged.
TEST(OnnxDetectorTest, ShippedGestureDetectorMatchesPyTorch) {
  const std::string dir = DIVERLINK_SOURCE_DIR "/models/gesture-detector";
  EXPECT_LE(MaxDifferenceFromReference(dir), 1e-4);
  auto builtin = LoadBuiltinDetectorModel(kDefaultGestureDetector);
  ASSERT_TRUE(builtin.ok()) << builtin.status();
  auto files = LoadDetectorModel(dir + "/model.textproto");
  ASSERT_TRUE(files.ok()) << files.status();
  EXPECT_EQ((*builtin)->onnx, (*files)->onnx);
  EXPECT_EQ((*builtin)->description.DebugString(),
            (*files)->description.DebugString());
}

// The smoke run's exports, one per architecture, and the SSD and YOLO
// layout examples of training/export_layout_examples.py (training_test
// writes them first: CTest orders the two by a fixture).
std::string SmokeExport(const std::string& name) {
  return std::string(DIVERLINK_BINARY_DIR) + "/training-smoke/" + name;
}

// A case's name: the export's, as a test name may spell it.
std::string ExportName(const ::testing::TestParamInfo<const char*>& info) {
  std::string name = info.param;
  std::replace(name.begin(), name.end(), '-', '_');
  return name;
}

class ExportedArchitectureTest : public ::testing::TestWithParam<const char*> {
};

TEST_P(ExportedArchitectureTest, MatchesPyTorch) {
  const std::string dir = SmokeExport(GetParam());
  if (!std::filesystem::exists(dir + "/model.textproto"))
    GTEST_SKIP() << "no smoke-run export at " << dir;
  EXPECT_LE(MaxDifferenceFromReference(dir), 1e-4);
}

INSTANTIATE_TEST_SUITE_P(Architectures, ExportedArchitectureTest,
                         ::testing::Values("compact", "paper", "ssd", "yolo",
                                           "gesture-detector"),
                         ExportName);

// A lab's own model through the generic adapter, end to end: the layout
// examples' hand-set weights score each cell of an 8 x 6 grid (80 px cells
// on a 640 x 480 frame) by its mean colour, a white cell as a diver and a
// yellow one as a robot, and report the cell as the box. Their channel
// orders and normalisations differ from the shipped model's, so a frame
// read in the wrong order would turn the yellow robot into a cyan diver.
class LayoutExampleTest : public ::testing::TestWithParam<const char*> {};

TEST_P(LayoutExampleTest, FindsBrightRectanglesAndNothingInTheDark) {
  const std::string dir = SmokeExport(GetParam());
  if (!std::filesystem::exists(dir + "/model.textproto"))
    GTEST_SKIP() << "no layout example at " << dir;
  absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> model =
      LoadDetectorModel(dir + "/model.textproto");
  ASSERT_TRUE(model.ok()) << model.status();
  absl::StatusOr<std::unique_ptr<OnnxDetector>> detector =
      OnnxDetector::Create(*model);
  ASSERT_TRUE(detector.ok()) << detector.status();

  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(20, 20, 20));
  absl::StatusOr<std::vector<Detection>> found =
      (*detector)->Detect(frame, absl::Now());
  ASSERT_TRUE(found.ok()) << found.status();
  EXPECT_TRUE(found->empty());

  // Cell-sized rectangles 8 px right of and below the cells at column 3,
  // row 2 and column 6, row 4, so that each covers 81% of its cell (which
  // then scores 0.89 or more) and 9% or less of a neighbour (below 0.05).
  // The cell box's IoU with its rectangle is 72^2 / (2 x 80^2 - 72^2) =
  // 0.68; 0.5, the evaluation's bar for a correct box, holds for offsets up
  // to 14 px.
  const cv::Rect2f white(248, 168, 80, 80), yellow(488, 328, 80, 80);
  cv::rectangle(frame, white, cv::Scalar(255, 255, 255), cv::FILLED);
  cv::rectangle(frame, yellow, cv::Scalar(0, 230, 255), cv::FILLED);
  found = (*detector)->Detect(frame, absl::Now());
  ASSERT_TRUE(found.ok()) << found.status();
  ASSERT_EQ(found->size(), 2u);
  for (const Detection& d : *found) {
    const bool diver = d.object_class == ObjectClass::kDiver;
    const cv::Rect2f& expected = diver ? white : yellow;
    const cv::Rect2f cell =
        diver ? cv::Rect2f(240, 160, 80, 80) : cv::Rect2f(480, 320, 80, 80);
    EXPECT_GE(Iou(d.box, expected), 0.5f) << (diver ? "diver" : "robot");
    EXPECT_NEAR(d.box.x, cell.x, 1e-3);
    EXPECT_NEAR(d.box.y, cell.y, 1e-3);
    EXPECT_NEAR(d.box.width, cell.width, 1e-3);
    EXPECT_NEAR(d.box.height, cell.height, 1e-3);
    EXPECT_GT(d.confidence, 0.8f);
  }
  EXPECT_NE((*found)[0].object_class, (*found)[1].object_class);
}

INSTANTIATE_TEST_SUITE_P(Layouts, LayoutExampleTest,
                         ::testing::Values("ssd", "yolo"), ExportName);

TEST(OnnxDetectorTest, ShippedModelFindsNothingInEmptyWaterAndIsStateless) {
  absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> model =
      LoadDetectorModel(kShippedModel);
  ASSERT_TRUE(model.ok()) << model.status();
  absl::StatusOr<std::unique_ptr<OnnxDetector>> detector =
      OnnxDetector::Create(*model);
  ASSERT_TRUE(detector.ok()) << detector.status();
  EXPECT_FALSE((*detector)->needs_sequence());
  const cv::Mat water(480, 640, CV_8UC3, cv::Scalar(140, 120, 40));
  absl::StatusOr<std::vector<Detection>> found =
      (*detector)->Detect(water, absl::Now());
  ASSERT_TRUE(found.ok()) << found.status();
  EXPECT_TRUE(found->empty());
  const cv::Mat grey(480, 640, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ((*detector)->Detect(grey, absl::Now()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// A network is set up (run once, on grey) when it is built, not on its
// first image: its outputs are there already, one per name. That run may
// change no later answer: an image's outputs do not depend on what the
// network saw before.
TEST(OnnxNetworkTest, CreateRunsTheNetworkOnceAndAnswersKeepNoState) {
  absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> model =
      LoadDetectorModel(kShippedModel);
  ASSERT_TRUE(model.ok()) << model.status();
  absl::StatusOr<OnnxNetwork> network = OnnxNetwork::Create(*model);
  ASSERT_TRUE(network.ok()) << network.status();
  ASSERT_EQ(network->outputs().size(), network->output_names().size());
  for (const cv::Mat& out : network->outputs()) EXPECT_GT(out.total(), 0u);

  cv::Mat frame(480, 640, CV_8UC3), other(480, 640, CV_8UC3);
  cv::randu(frame, 0, 256);
  cv::randu(other, 0, 256);
  ASSERT_TRUE(network->Forward(frame).ok());
  std::vector<cv::Mat> first;
  for (const cv::Mat& out : network->outputs()) first.push_back(out.clone());
  ASSERT_TRUE(network->Forward(other).ok());
  ASSERT_TRUE(network->Forward(frame).ok());
  for (size_t i = 0; i < first.size(); ++i) {
    EXPECT_EQ(cv::norm(first[i], network->outputs()[i], cv::NORM_INF), 0.0)
        << network->output_names()[i];
  }
}

TEST(BuiltinModelTest, TheShippedModelIsCompiledInUnchanged) {
  auto builtin = LoadBuiltinDetectorModel(kDefaultDiverModel);
  ASSERT_TRUE(builtin.ok()) << builtin.status();
  EXPECT_EQ((*builtin)->source, "builtin:diver-compact");
  auto files = LoadDetectorModel(kShippedModel);
  ASSERT_TRUE(files.ok()) << files.status();
  EXPECT_EQ((*builtin)->onnx, (*files)->onnx);
  EXPECT_EQ((*builtin)->description.DebugString(),
            (*files)->description.DebugString());
  EXPECT_EQ(LoadBuiltinDetectorModel("yolo").status().code(),
            absl::StatusCode::kNotFound);
}

// A copy of the shipped description with one line replaced, in a temporary
// folder beside a copy of the network.
class DescriptionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ("onnx-desc-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_);
    std::filesystem::copy_file(
        DIVERLINK_SOURCE_DIR "/models/diver-compact/model.onnx",
        dir_ / "model.onnx", std::filesystem::copy_options::overwrite_existing);
    std::ifstream in(kShippedModel);
    shipped_.assign(std::istreambuf_iterator<char>(in), {});
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  absl::StatusOr<std::shared_ptr<const LoadedDetectorModel>> LoadModel(
      const std::string& from, const std::string& to) {
    std::string text = shipped_;
    const size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) text.replace(at, from.size(), to);
    const std::string path = (dir_ / "model.textproto").string();
    std::ofstream(path) << text;
    return LoadDetectorModel(path);
  }
  absl::Status Load(const std::string& from, const std::string& to) {
    return LoadModel(from, to).status();
  }

  std::filesystem::path dir_;
  std::string shipped_;
};

TEST_F(DescriptionTest, CopyLoads) { EXPECT_TRUE(Load("", "").ok()); }

TEST_F(DescriptionTest, BadFieldsAreNamed) {
  struct Case {
    const char* from;
    const char* to;
    const char* message;
  };
  for (const Case& c : {
           Case{"input_width: 160", "input_width: 0", "input_width: must be"},
           Case{"channel_order: CHANNEL_ORDER_RGB", "", "channel_order"},
           Case{"mean: 0\n", "", "mean: needs 3 values, has 2"},
           Case{"scale: 0.00392156863\n", "scale: -1\n",
                "scale: values must be positive"},
           Case{"scale: 0.00392156863\n", "scale: inf\n",
                "scale: values must be positive and finite, not inf"},
           Case{"mean: 0\n", "mean: nan\n",
                "mean: values must be finite, not nan"},
           Case{"layout: OUTPUT_LAYOUT_CENTER_GRID", "", "layout: missing"},
           Case{"output_names: \"boxes\"", "output_names: \"nope\"",
                "the network has no output \"nope\""},
           Case{"score_threshold:", "score_threshold: 2 #",
                "score_threshold: must be in [0, 1]"},
           Case{"input_height: 128", "input_height: banana", ":6:"},
       }) {
    absl::Status s = Load(c.from, c.to);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.from;
    EXPECT_THAT(s.message(), HasSubstr(c.message)) << c.from;
    EXPECT_THAT(s.message(), HasSubstr("model.textproto")) << c.from;
  }
}

// Class names are the detector's business: any detector model loads, and
// the diver detector refuses one with neither "diver" nor "robot".
TEST_F(DescriptionTest, DiverDetectorNeedsADiverOrRobotClass) {
  auto model = LoadModel("class_names: \"diver\"\nclass_names: \"robot\"",
                         "class_names: \"fish\"\nclass_names: \"coral\"");
  ASSERT_TRUE(model.ok()) << model.status();
  auto detector = OnnxDetector::Create(*model);
  EXPECT_EQ(detector.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(detector.status().message(),
              HasSubstr("class_names: none is \"diver\" or \"robot\""));
  EXPECT_THAT(detector.status().message(), HasSubstr("model.textproto"));

  // Its boxes by class index are still there for another detector.
  auto boxes = OnnxBoxDetector::Create(*model, {true, false});
  ASSERT_TRUE(boxes.ok()) << boxes.status();
  const cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(90, 60, 20));
  auto found = boxes->Detect(frame);
  ASSERT_TRUE(found.ok()) << found.status();
  for (const ClassDetection& d : *found) EXPECT_EQ(d.class_index, 0);
  EXPECT_EQ(OnnxBoxDetector::Create(*model, {true}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(DescriptionTest, MissingOrBrokenNetworkIsNamed) {
  absl::Status missing =
      Load("onnx_file: \"model.onnx\"", "onnx_file: \"absent.onnx\"");
  EXPECT_EQ(missing.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(missing.message(), HasSubstr("absent.onnx"));

  std::ofstream(dir_ / "model.onnx") << "not a network";
  absl::Status broken = Load("", "");
  EXPECT_EQ(broken.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(broken.message(), HasSubstr("OpenCV cannot read model.onnx"));
}

// --- Output layouts on hand-made tensors. -----------------------------------

OutputDecoding Decoding(std::vector<bool> reported) {
  OutputDecoding d;
  d.input = cv::Size(100, 50);
  d.image = cv::Size(200, 100);  // Boxes scale by 2.
  d.reported = std::move(reported);
  d.score_threshold = 0.5f;
  d.nms_iou = 0.5f;
  return d;
}

cv::Mat Blob(std::vector<int> shape, std::vector<float> values) {
  cv::Mat m(static_cast<int>(shape.size()), shape.data(), CV_32F,
            cv::Scalar(0));
  std::copy(values.begin(), values.end(), m.ptr<float>());
  return m;
}

TEST(DecodeTest, ClassifyRegressReportsTheBestNonBackgroundClass) {
  const OutputDecoding d = Decoding({true, true, false});
  const cv::Mat boxes =
      Blob({1, 12}, {0.1f, 0.2f, 0.5f, 0.6f, 0, 0, 1, 1, 0, 0, 1, 1});
  auto found = DecodeClassifyRegress({Blob({1, 3}, {3, 0, 0}), boxes}, d);
  ASSERT_TRUE(found.ok()) << found.status();
  ASSERT_EQ(found->size(), 1u);
  EXPECT_EQ((*found)[0].class_index, 0);
  EXPECT_NEAR((*found)[0].box.x, 20, 1e-4);  // 0.1 x 100 input px x 2.
  EXPECT_NEAR((*found)[0].box.height, 40, 1e-4);
  EXPECT_NEAR((*found)[0].confidence, std::exp(3.0) / (std::exp(3.0) + 2),
              1e-5);
  // Background wins: nothing.
  found = DecodeClassifyRegress({Blob({1, 3}, {0, 0, 3}), boxes}, d);
  ASSERT_TRUE(found.ok());
  EXPECT_TRUE(found->empty());
  // Wrong shapes are named.
  EXPECT_THAT(DecodeClassifyRegress({Blob({1, 2}, {0, 0}), boxes}, d)
                  .status()
                  .message(),
              HasSubstr("wants outputs [1, 3] and [1, 12]"));
}

TEST(DecodeTest, CenterGridFindsPeaksAndTheirBoxes) {
  const OutputDecoding d = Decoding({true, true});
  // A 2x4 grid over the 100x50 input: 25 px cells.
  std::vector<float> centres(2 * 8, -10.0f);
  centres[1 * 4 + 2] = 2.0f;              // Diver peak at row 1, col 2.
  centres[1 * 4 + 1] = 1.0f;              // Its weaker neighbour: not a peak.
  centres[8 + 0 * 4 + 0] = 0.5f;          // Robot peak at row 0, col 0.
  std::vector<float> boxes(4 * 8, 0.0f);  // Centres mid-cell (sigmoid 0).
  boxes[2 * 8 + 1 * 4 + 2] = std::log(20.0f);  // Diver 20 x 10 input px.
  boxes[3 * 8 + 1 * 4 + 2] = std::log(10.0f);
  auto found = DecodeCenterGrid(
      {Blob({1, 2, 2, 4}, centres), Blob({1, 4, 2, 4}, boxes)}, d);
  ASSERT_TRUE(found.ok()) << found.status();
  ASSERT_EQ(found->size(), 2u);
  const ClassDetection& diver = (*found)[0];
  EXPECT_EQ(diver.class_index, 0);
  // Centre (2.5 x 25, 1.5 x 25) = (62.5, 37.5) input px, 20 x 10 -> x2.
  EXPECT_NEAR(diver.box.x, (62.5 - 10) * 2, 1e-3);
  EXPECT_NEAR(diver.box.y, (37.5 - 5) * 2, 1e-3);
  EXPECT_NEAR(diver.box.width, 40, 1e-3);
  EXPECT_NEAR(diver.confidence, 1 / (1 + std::exp(-2.0)), 1e-5);
  EXPECT_EQ((*found)[1].class_index, 1);
  // A grid with the wrong class count is refused.
  EXPECT_THAT(
      DecodeCenterGrid({Blob({1, 3, 2, 4}, {}), Blob({1, 4, 2, 4}, {})}, d)
          .status()
          .message(),
      HasSubstr("wants outputs [1, 2, H, W]"));
}

TEST(DecodeTest, SsdAndYoloSuppressOverlapsPerClass) {
  OutputDecoding d = Decoding({false, true});
  // Three SSD boxes: two overlapping divers and a separate one.
  const cv::Mat boxes = Blob({1, 3, 4}, {0.1f, 0.1f, 0.5f, 0.5f,   //
                                         0.12f, 0.1f, 0.5f, 0.5f,  //
                                         0.6f, 0.6f, 0.9f, 0.9f});
  const cv::Mat scores = Blob({1, 3, 2}, {0.1f, 0.9f, 0.2f, 0.8f, 0.3f, 0.7f});
  auto ssd = DecodeSsd({boxes, scores}, d);
  ASSERT_TRUE(ssd.ok()) << ssd.status();
  ASSERT_EQ(ssd->size(), 2u);
  EXPECT_FLOAT_EQ((*ssd)[0].confidence, 0.9f);
  EXPECT_FLOAT_EQ((*ssd)[1].confidence, 0.7f);

  // YOLO rows: cx, cy, w, h (input px), objectness, two class probabilities.
  const cv::Mat rows = Blob({1, 2, 7}, {50, 25, 20, 10, 0.9f, 0.1f, 0.9f,  //
                                        50, 25, 20, 10, 0.4f, 0.1f, 0.9f});
  auto yolo = DecodeYolo({rows}, d);
  ASSERT_TRUE(yolo.ok()) << yolo.status();
  ASSERT_EQ(yolo->size(), 1u);  // The second scores 0.36 < 0.5.
  EXPECT_NEAR((*yolo)[0].confidence, 0.81f, 1e-6);
  EXPECT_NEAR((*yolo)[0].box.x, 80, 1e-4);  // (50 - 10) x 2.
  EXPECT_THAT(DecodeYolo({rows, rows}, d).status().message(),
              HasSubstr("YOLO needs 1 outputs"));
}

TEST(DecodeTest, BoxesAreClippedToTheImage) {
  OutputDecoding d = Decoding({true});
  d.nms_iou = 0;
  const cv::Mat rows = Blob({1, 1, 6}, {95, 45, 20, 20, 1, 1});
  auto yolo = DecodeYolo({rows}, d);
  ASSERT_TRUE(yolo.ok());
  ASSERT_EQ(yolo->size(), 1u);
  EXPECT_FLOAT_EQ((*yolo)[0].box.br().x, 200);
  EXPECT_FLOAT_EQ((*yolo)[0].box.br().y, 100);
}

// A network that overflows (an fp16 export, a bad input) puts NaN in its
// outputs: no box with a NaN corner or confidence is reported, and the good
// ones beside it still are.
TEST(DecodeTest, NotANumberIsNeverReported) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  OutputDecoding d = Decoding({false, true});
  const cv::Mat boxes = Blob({1, 3, 4}, {0.1f, 0.1f, nan, 0.5f,   //
                                         0.6f, 0.6f, 0.9f, 0.9f,  //
                                         0.1f, 0.6f, 0.3f, 0.9f});
  const cv::Mat scores = Blob({1, 3, 2}, {0.1f, 0.9f, 0.1f, nan, 0.2f, 0.8f});
  auto ssd = DecodeSsd({boxes, scores}, d);
  ASSERT_TRUE(ssd.ok()) << ssd.status();
  ASSERT_EQ(ssd->size(), 1u);
  EXPECT_FLOAT_EQ((*ssd)[0].confidence, 0.8f);

  const cv::Mat rows = Blob({1, 3, 7}, {nan, 25, 20, 10, 0.9f, 0.1f, 0.9f,  //
                                        50,  25, 20, 10, nan,  0.1f, 0.9f,  //
                                        20,  10, 8,  8,  0.9f, 0.1f, 0.9f});
  auto yolo = DecodeYolo({rows}, d);
  ASSERT_TRUE(yolo.ok()) << yolo.status();
  ASSERT_EQ(yolo->size(), 1u);
  EXPECT_NEAR((*yolo)[0].confidence, 0.81f, 1e-6);
}

// Many classes (e.g. ten gestures and a background): boxes keep their
// class index, and only boxes of one index suppress each other.
TEST(DecodeTest, ClassIndicesAreKeptAndSuppressedApart) {
  std::vector<bool> reported(11, true);
  reported[0] = false;  // Background.
  const OutputDecoding d = Decoding(reported);
  // SSD: three boxes on one spot, the best classes 3, 3 and 7, and a
  // background box.
  const cv::Mat boxes = Blob({1, 4, 4}, {0.1f, 0.1f, 0.3f, 0.5f,  //
                                         0.1f, 0.1f, 0.3f, 0.5f,  //
                                         0.1f, 0.1f, 0.3f, 0.5f,  //
                                         0.5f, 0.5f, 0.9f, 0.9f});
  std::vector<float> p(4 * 11, 0.0f);
  p[0 * 11 + 3] = 0.9f;
  p[1 * 11 + 3] = 0.8f;
  p[2 * 11 + 7] = 0.6f;
  p[3 * 11 + 0] = 0.99f;
  auto found =
      DecodeOutputs(OUTPUT_LAYOUT_SSD, {boxes, Blob({1, 4, 11}, p)}, d);
  ASSERT_TRUE(found.ok()) << found.status();
  ASSERT_EQ(found->size(), 2u);
  EXPECT_EQ((*found)[0].class_index, 3);
  EXPECT_FLOAT_EQ((*found)[0].confidence, 0.9f);
  EXPECT_EQ((*found)[1].class_index, 7);

  // The same through YOLO rows.
  std::vector<float> rows(2 * 16, 0.0f);
  for (int r = 0; r < 2; ++r) {
    rows[r * 16 + 0] = 20;
    rows[r * 16 + 1] = 15;
    rows[r * 16 + 2] = 10;
    rows[r * 16 + 3] = 10;
    rows[r * 16 + 4] = 1;
  }
  rows[0 * 16 + 5 + 9] = 0.7f;
  rows[1 * 16 + 5 + 0] = 0.9f;  // Background: ignored.
  auto yolo = DecodeOutputs(OUTPUT_LAYOUT_YOLO, {Blob({1, 2, 16}, rows)}, d);
  ASSERT_TRUE(yolo.ok()) << yolo.status();
  ASSERT_EQ(yolo->size(), 1u);
  EXPECT_EQ((*yolo)[0].class_index, 9);

  // A classifier's layout is not a detector's.
  EXPECT_THAT(DecodeOutputs(OUTPUT_LAYOUT_CLASSIFIER, {}, d).status().message(),
              HasSubstr("not a detector layout"));
}

// any_class: an object split between two classes, each below the
// threshold, is found by their sum, named by the better one; and boxes of
// different classes on one spot suppress each other.
TEST(DecodeTest, AnyClassFindsObjectsSplitBetweenClasses) {
  OutputDecoding d = Decoding({true, true, false});  // The third: background.
  // Centre grid, 2x4 cells, three classes: at (1, 2) classes 0 and 1 score
  // 0.3 and 0.35 (sum 0.65), the background 0.9; elsewhere nothing.
  auto logit = [](float p) { return std::log(p / (1 - p)); };
  std::vector<float> centres(3 * 8, -10.0f);
  centres[0 * 8 + 6] = logit(0.3f);
  centres[1 * 8 + 6] = logit(0.35f);
  centres[2 * 8 + 6] = logit(0.9f);
  const std::vector<float> boxes(4 * 8, 0.0f);
  const std::vector<cv::Mat> grid = {Blob({1, 3, 2, 4}, centres),
                                     Blob({1, 4, 2, 4}, boxes)};
  auto per_class = DecodeCenterGrid(grid, d);
  ASSERT_TRUE(per_class.ok()) << per_class.status();
  EXPECT_TRUE(per_class->empty());
  d.any_class = true;
  auto any = DecodeCenterGrid(grid, d);
  ASSERT_TRUE(any.ok()) << any.status();
  ASSERT_EQ(any->size(), 1u);
  EXPECT_EQ((*any)[0].class_index, 1);
  EXPECT_NEAR((*any)[0].confidence, 0.65f, 1e-5);  // Background not counted.
  EXPECT_NEAR((*any)[0].box.x, (62.5 - 0.5) * 2, 1e-3);  // 1 x 1 input px.

  // SSD: two priors on one spot, their best classes 0 (0.3 + 0.3: a tie
  // goes to the first) and 1 (0.2 + 0.4): both found by their sums, one
  // kept across classes.
  const cv::Mat ssd_boxes = Blob({1, 2, 4}, {0.1f, 0.1f, 0.5f, 0.5f,  //
                                             0.1f, 0.1f, 0.5f, 0.5f});
  const cv::Mat scores = Blob({1, 2, 3}, {0.3f, 0.3f, 0.4f, 0.2f, 0.4f, 0.4f});
  d.any_class = false;
  auto ssd = DecodeSsd({ssd_boxes, scores}, d);
  ASSERT_TRUE(ssd.ok()) << ssd.status();
  EXPECT_TRUE(ssd->empty());
  d.any_class = true;
  ssd = DecodeSsd({ssd_boxes, scores}, d);
  ASSERT_TRUE(ssd.ok()) << ssd.status();
  ASSERT_EQ(ssd->size(), 1u);
  EXPECT_NEAR((*ssd)[0].confidence, 0.6f, 1e-6);

  // YOLO: objectness 0.9 x (0.3 + 0.4) = 0.63, named by class 1.
  const cv::Mat rows =
      Blob({1, 1, 8}, {50, 25, 20, 10, 0.9f, 0.3f, 0.4f, 0.3f});
  auto yolo = DecodeYolo({rows}, d);
  ASSERT_TRUE(yolo.ok()) << yolo.status();
  ASSERT_EQ(yolo->size(), 1u);
  EXPECT_EQ((*yolo)[0].class_index, 1);
  EXPECT_NEAR((*yolo)[0].confidence, 0.63f, 1e-6);

  // Classify + regress: the reported classes' soft-max probabilities add
  // up (e^1 + e^1.01 over the three, the background's e^1.5 included),
  // the box is the best reported class's.
  const cv::Mat cr_boxes =
      Blob({1, 12}, {0, 0, 1, 1, 0.1f, 0.2f, 0.5f, 0.6f, 0, 0, 1, 1});
  auto cr =
      DecodeClassifyRegress({Blob({1, 3}, {1, 1.01f, 1.5f}), cr_boxes}, d);
  ASSERT_TRUE(cr.ok()) << cr.status();
  ASSERT_EQ(cr->size(), 1u);
  EXPECT_EQ((*cr)[0].class_index, 1);
  const double e = std::exp(1.0) + std::exp(1.01);
  EXPECT_NEAR((*cr)[0].confidence, e / (e + std::exp(1.5)), 1e-5);
  EXPECT_NEAR((*cr)[0].box.x, 20, 1e-4);
}

}  // namespace
}  // namespace diverlink::perception
