// SPDX-License-Identifier: Apache-2.0
//
// The console's recording: results are drawn where their boxes are, the
// video opens with the frames and size written, and bad input (a preview
// that is not a JPEG, a file that cannot be written) gets a clear error
// without losing what was recorded.

#include <filesystem>
#include <vector>

#include "client/console/record.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/videoio.hpp"
#include "tests/server_process.h"

namespace diverlink::console {
namespace {

using ::testing::HasSubstr;

void SetBox(float x0, float y0, float x1, float y1, v1::BoundingBox& b) {
  b.set_x_min(x0);
  b.set_y_min(y0);
  b.set_x_max(x1);
  b.set_y_max(y1);
}

v1::FrameResult DiverAndHands() {
  v1::FrameResult r;
  r.set_sequence(42);
  v1::DiverDetection* d = r.add_divers();
  d->set_object_class(v1::DiverDetection::DIVER);
  d->set_track_id(3);
  d->set_confidence(0.9f);
  d->set_source(v1::DETECTION_SOURCE_CNN);
  SetBox(0.25f, 0.25f, 0.75f, 0.75f, *d->mutable_normalized_box());
  v1::HandDetection* h = r.add_hands();
  h->set_gesture(v1::GESTURE_FIVE);
  h->set_side(v1::HAND_SIDE_LEFT);
  SetBox(0.6f, 0.3f, 0.7f, 0.4f, *h->mutable_normalized_box());
  r.mutable_decoder()->set_state("AFTER_STOP");
  r.mutable_decoder()->mutable_held_token()->set_name("HOVER");
  r.mutable_decoder()->mutable_held_token()->set_value(-1);
  r.mutable_decoder()->set_held_frames(5);
  r.mutable_decoder()->set_hold_frames(10);
  r.mutable_decoder()->set_held_token_valid(true);
  return r;
}

std::string Jpeg(const cv::Mat& image) {
  std::vector<uchar> bytes;
  cv::imencode(".jpg", image, bytes);
  return std::string(bytes.begin(), bytes.end());
}

TEST(AnnotateTest, BoxesAreDrawnWhereTheirNormalisedCoordinatesSay) {
  cv::Mat image(480, 640, CV_8UC3, cv::Scalar(0, 0, 0));
  Annotate(DiverAndHands(), "STOP HOVER 20s GO", image);
  // The diver's box edge (green) at x = 160, y = 240, inside untouched.
  const cv::Vec3b edge = image.at<cv::Vec3b>(240, 160);
  EXPECT_GT(edge[1], 150);
  EXPECT_LT(edge[2], 120);
  EXPECT_EQ(image.at<cv::Vec3b>(200, 300), cv::Vec3b(0, 0, 0));
  // The left hand's box (blue-orange) at x = 384, y = 170.
  const cv::Vec3b hand = image.at<cv::Vec3b>(170, 384);
  EXPECT_GT(hand[0], 150);
  // The held token's bar, half filled, is drawn in the bottom strip.
  const cv::Mat bottom = image(cv::Rect(0, 400, 640, 80));
  EXPECT_GT(cv::countNonZero(bottom.reshape(1)), 500);
}

TEST(AnnotateTest, AFlatOrTinyImageIsDrawnOnWithoutFault) {
  for (const cv::Size size :
       {cv::Size(640, 2), cv::Size(3, 3), cv::Size(1, 400)}) {
    cv::Mat image(size, CV_8UC3, cv::Scalar(0, 0, 0));
    Annotate(DiverAndHands(), "STOP HOVER 20s GO", image);
    EXPECT_EQ(image.size(), size);
  }
}

TEST(VideoRecorderTest, WritesAVideoThatOpensWithItsFramesAndSize) {
  for (const char* name : {"/watch.avi", "/watch.mp4"}) {
    const std::string path = testing::MakeTempDir() + name;
    auto recorder = VideoRecorder::Create(path, 5);
    ASSERT_TRUE(recorder.ok()) << recorder.status();
    // 320x240 previews are drawn at the minimum width, 640x480.
    const cv::Mat preview(240, 320, CV_8UC3, cv::Scalar(120, 90, 30));
    for (int i = 0; i < 7; ++i) {
      ASSERT_TRUE((*recorder)->Add(Jpeg(preview), DiverAndHands(), "").ok());
    }
    // A corrupt preview is refused and costs only itself.
    const absl::Status bad =
        (*recorder)->Add("not a jpeg", DiverAndHands(), "");
    EXPECT_EQ(bad.code(), absl::StatusCode::kDataLoss);
    EXPECT_THAT(std::string(bad.message()), HasSubstr("frame 42"));
    // A preview of another size is scaled to the video's.
    ASSERT_TRUE((*recorder)
                    ->Add(Jpeg(cv::Mat(120, 200, CV_8UC3, cv::Scalar(9))),
                          DiverAndHands(), "")
                    .ok());
    EXPECT_EQ((*recorder)->frames(), 8);
    (*recorder)->Close();

    cv::VideoCapture video(path);
    ASSERT_TRUE(video.isOpened()) << path;
    int frames = 0;
    cv::Mat frame;
    while (video.read(frame)) {
      ++frames;
      EXPECT_EQ(frame.cols, 640);
      EXPECT_EQ(frame.rows, 480);
    }
    EXPECT_EQ(frames, 8) << path;
  }
}

TEST(VideoRecorderTest, BadFilesAreRefusedUpFront) {
  EXPECT_EQ(VideoRecorder::Create("/tmp/watch.gif", 5).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(VideoRecorder::Create("/tmp/watch.avi", 0).status().code(),
            absl::StatusCode::kInvalidArgument);
  const absl::Status missing =
      VideoRecorder::Create("/nonexistent-dir/watch.avi", 5).status();
  EXPECT_EQ(missing.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.message()), HasSubstr("/nonexistent-dir"));
}

TEST(VideoRecorderTest, ARecordingWithoutFramesLeavesNoFile) {
  const std::string path = testing::MakeTempDir() + "/empty.avi";
  {
    auto recorder = VideoRecorder::Create(path, 5);
    ASSERT_TRUE(recorder.ok());
  }
  EXPECT_FALSE(std::filesystem::exists(path));
}

}  // namespace
}  // namespace diverlink::console
