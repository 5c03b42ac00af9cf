// SPDX-License-Identifier: Apache-2.0
//
// The pilot's inputs: its config (embedded defaults, a file on top, clear
// errors) and its frame sources (image folders in numeric order, unreadable
// files skipped with a reason, missing sources refused).

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "client/frame_source.h"
#include "client/pilot/closed_loop.h"
#include "client/pilot/config.h"
#include "client/pilot/pilot.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/videoio.hpp"
#include "tests/server_process.h"

namespace diverlink::pilot {
namespace {

using client::CapturedFrame;
using client::ListImages;
using client::OpenFrameSource;
using client::Pacing;
using ::testing::HasSubstr;

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

TEST(PilotConfigTest, TheEmbeddedDefaultsAreValidAndComplete) {
  const PilotConfig c = DefaultPilotConfig();
  EXPECT_TRUE(ValidatePilotConfig(c).ok()) << ValidatePilotConfig(c);
  EXPECT_EQ(c.control_rate_hz(), 20);
  EXPECT_GT(c.servo().yaw().kp(), 0);
  EXPECT_EQ(c.program_size(), 2);
  EXPECT_EQ(c.parameter_size(), 6);
}

TEST(PilotConfigTest, AFileOnTopWinsAndReplacesTablesWhole) {
  const std::string dir = testing::MakeTempDir();
  WriteFile(dir + "/pilot.textproto", R"(
    control_rate_hz: 50
    servo { yaw { kp: 2 } }
    program { number: 3 name: "dive" step { task: DOWN duration { seconds: 4 } } }
  )");
  auto c = LoadPilotConfig(dir + "/pilot.textproto");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->control_rate_hz(), 50);
  EXPECT_EQ(c->servo().yaw().kp(), 2);
  // What the file did not touch keeps its default.
  EXPECT_EQ(c->servo().yaw().output_max(), 1);
  EXPECT_EQ(c->camera().jpeg_quality(),
            DefaultPilotConfig().camera().jpeg_quality());
  ASSERT_EQ(c->program_size(), 1);
  EXPECT_EQ(c->program(0).name(), "dive");
  EXPECT_EQ(c->parameter_size(), 6);  // Not given: the default table.
}

TEST(PilotConfigTest, ErrorsNameTheFileAndThePlace) {
  const std::string dir = testing::MakeTempDir();
  WriteFile(dir + "/bad.textproto", "servo {\n  yaw { kp: fast }\n}\n");
  auto c = LoadPilotConfig(dir + "/bad.textproto");
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(c.status().message()),
              HasSubstr(dir + "/bad.textproto:2:"));
  EXPECT_EQ(LoadPilotConfig(dir + "/none.textproto").status().code(),
            absl::StatusCode::kNotFound);
  auto bad = PilotConfigFromText("camera { jpeg_quality: 101 }", "flags");
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr("jpeg_quality"));
  bad = PilotConfigFromText("link { target: \"serial:/dev/ttyS0\" }", "flags");
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr("serial"));
  bad = PilotConfigFromText("link { target: \"sim\" }", "flags");
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr("sim: camera"));
}

TEST(FrameSourceTest, AFolderPlaysInTheOrderOfTheNumbersInTheNames) {
  const std::string dir = testing::MakeTempDir();
  const cv::Mat image(24, 32, CV_8UC3, cv::Scalar(10, 20, 30));
  for (const char* name :
       {"frame10.png", "frame9.png", "frame100.jpg", "cover.png"}) {
    ASSERT_TRUE(cv::imwrite(dir + "/" + name, image));
  }
  WriteFile(dir + "/notes.txt", "not an image");
  auto files = ListImages(dir);
  ASSERT_TRUE(files.ok()) << files.status();
  std::vector<std::string> names;
  for (const std::string& f : *files) names.push_back(f.substr(dir.size() + 1));
  EXPECT_THAT(names, ::testing::ElementsAre("frame9.png", "frame10.png",
                                            "frame100.jpg", "cover.png"));

  auto source = OpenFrameSource("dir:" + dir, 10);
  ASSERT_TRUE(source.ok()) << source.status();
  auto first = (*source)->Next();
  auto second = (*source)->Next();
  ASSERT_TRUE(first.ok() && second.ok());
  EXPECT_EQ(first->bgr.size(), image.size());
  EXPECT_EQ(second->time - first->time, absl::Milliseconds(100));
}

// A pilot held up (a slow link) is handed the frame due now, as from a live
// camera, not a backlog of stale ones.
TEST(FrameSourceTest, AFolderSkipsWhatIsAlreadyPastWhenThePilotIsBehind) {
  const std::string dir = testing::MakeTempDir();
  for (int i = 0; i < 30; ++i) {
    ASSERT_TRUE(cv::imwrite(absl::StrCat(dir, "/", i, ".png"),
                            cv::Mat(8, 8, CV_8UC3, cv::Scalar(i))));
  }
  const absl::Time opened = absl::Now();
  auto source = OpenFrameSource("dir:" + dir, 100);
  ASSERT_TRUE(source.ok()) << source.status();
  absl::SleepFor(absl::Milliseconds(120));  // Twelve frames' worth.
  auto late = (*source)->Next();
  ASSERT_TRUE(late.ok()) << late.status();
  EXPECT_GE((*source)->skipped(), 10);
  // The frame keeps its place in the folder, so the skip shows as a gap.
  EXPECT_EQ(late->index, (*source)->skipped());
  EXPECT_GE(late->time - opened, absl::Milliseconds(100));
  int rest = 0;
  while ((*source)->Next().ok()) ++rest;
  EXPECT_EQ(rest + 1 + (*source)->skipped(), 30);
}

TEST(FrameSourceTest, AnUnreadableImageIsSkippedWithItsNameAndTheRestPlays) {
  const std::string dir = testing::MakeTempDir();
  ASSERT_TRUE(cv::imwrite(dir + "/1.png", cv::Mat(8, 8, CV_8UC3)));
  WriteFile(dir + "/2.jpg", "truncated");
  ASSERT_TRUE(cv::imwrite(dir + "/3.png", cv::Mat(8, 8, CV_8UC3)));
  auto source = OpenFrameSource("dir:" + dir, 10);
  ASSERT_TRUE(source.ok());
  EXPECT_TRUE((*source)->Next().ok());
  auto broken = (*source)->Next();
  EXPECT_EQ(broken.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(std::string(broken.status().message()), HasSubstr("2.jpg"));
  EXPECT_TRUE((*source)->Next().ok());
  EXPECT_EQ((*source)->Next().status().code(), absl::StatusCode::kOutOfRange);
}

TEST(FrameSourceTest, MissingOrMisspelledSourcesAreRefusedByName) {
  const std::string dir = testing::MakeTempDir();
  EXPECT_EQ(OpenFrameSource("dir:" + dir, 10).status().code(),
            absl::StatusCode::kNotFound);  // No images in it.
  auto missing = OpenFrameSource("file:" + dir + "/dive.mp4", 10);
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("dive.mp4"));
  EXPECT_EQ(OpenFrameSource("device:front", 10).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OpenFrameSource("rtsp://cam", 10).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// A video of `frames` frames at `fps`.
std::string WriteVideo(int frames, double fps = 20) {
  const std::string path = testing::MakeTempDir() + "/dive.avi";
  // OpenCV's own MJPEG writer: no codec library needed.
  cv::VideoWriter writer(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps,
                         cv::Size(64, 48));
  EXPECT_TRUE(writer.isOpened());
  for (int i = 0; i < frames; ++i) {
    writer.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar::all(10 * i)));
  }
  return path;
}

TEST(FrameSourceTest, AVideoFilePlaysItsFramesInRealTimeThenEnds) {
  const std::string path = WriteVideo(4);
  auto source = OpenFrameSource("file:" + path, 10);
  ASSERT_TRUE(source.ok()) << source.status();
  std::vector<absl::Time> times;
  for (absl::StatusOr<CapturedFrame> f; (f = (*source)->Next()).ok();) {
    EXPECT_EQ(f->bgr.size(), cv::Size(64, 48));
    times.push_back(f->time);
  }
  ASSERT_EQ(times.size(), 4u);
  // The file's own 20 fps, not camera.fps.
  EXPECT_EQ(times[3] - times[0], absl::Milliseconds(150));
  EXPECT_EQ((*source)->Next().status().code(), absl::StatusCode::kOutOfRange);
}

// As a folder does: the frame due now, not the one after it (which would
// cost a frame and a wait).
TEST(FrameSourceTest, AVideoSkipsToTheFrameDueNowWhenThePilotIsBehind) {
  const std::string path = WriteVideo(6, 2);  // A frame every 500 ms.
  auto source = OpenFrameSource("file:" + path, 10);
  ASSERT_TRUE(source.ok()) << source.status();
  absl::SleepFor(absl::Milliseconds(750));  // Halfway through frame 1.
  const absl::Time asked = absl::Now();
  auto late = (*source)->Next();
  ASSERT_TRUE(late.ok()) << late.status();
  EXPECT_GE((*source)->skipped(), 1);
  EXPECT_EQ(late->index, (*source)->skipped());
  EXPECT_LE(late->time, asked) << "waited for a later frame";
  int rest = 0;
  while ((*source)->Next().ok()) ++rest;
  EXPECT_EQ(rest + 1 + (*source)->skipped(), 6);
}

// Every frame up to the end (or the first error).
std::vector<CapturedFrame> ReadAll(client::FrameSource& source) {
  std::vector<CapturedFrame> frames;
  for (absl::StatusOr<CapturedFrame> f; (f = source.Next()).ok();) {
    frames.push_back(std::move(*f));
  }
  return frames;
}

// Re-processing (diverlink-batch): however late the reader, every frame
// comes, stamped as real time would have stamped it.
TEST(FrameSourceTest, AFolderAsFastAsReadGivesEveryFrameAtItsOwnSpacing) {
  const std::string dir = testing::MakeTempDir();
  for (int i = 0; i < 30; ++i) {
    ASSERT_TRUE(cv::imwrite(absl::StrCat(dir, "/", i, ".png"),
                            cv::Mat(8, 8, CV_8UC3, cv::Scalar(i))));
  }
  auto source = OpenFrameSource("dir:" + dir, 100, Pacing::kAsFastAsRead);
  ASSERT_TRUE(source.ok()) << source.status();
  EXPECT_EQ((*source)->frame_count(), 30);
  absl::SleepFor(absl::Milliseconds(120));  // Real time would skip twelve.
  const std::vector<CapturedFrame> frames = ReadAll(**source);
  ASSERT_EQ(frames.size(), 30u);
  EXPECT_EQ((*source)->skipped(), 0);
  for (int i = 0; i < 30; ++i) {
    EXPECT_EQ(frames[i].index, i);
    EXPECT_EQ(frames[i].bgr.at<cv::Vec3b>(0, 0)[0], i);
    // i / fps in floating point: within a microsecond of i * 10 ms.
    EXPECT_LT(absl::AbsDuration(frames[i].time - frames[0].time -
                                absl::Milliseconds(10 * i)),
              absl::Microseconds(1));
  }
}

TEST(FrameSourceTest, AVideoAsFastAsReadGivesEveryFrameWithTheFilesTimes) {
  const std::string path = WriteVideo(12);
  auto source = OpenFrameSource("file:" + path, 10, Pacing::kAsFastAsRead);
  ASSERT_TRUE(source.ok()) << source.status();
  EXPECT_EQ((*source)->frame_count(), 12);
  absl::SleepFor(absl::Milliseconds(300));  // Real time would skip six.
  const std::vector<CapturedFrame> frames = ReadAll(**source);
  ASSERT_EQ(frames.size(), 12u);
  EXPECT_EQ((*source)->skipped(), 0);
  for (int i = 0; i < 12; ++i) {
    EXPECT_EQ(frames[i].index, i);
    // The file's own 20 fps, not camera.fps.
    EXPECT_EQ(frames[i].time - frames[0].time, absl::Milliseconds(50 * i));
  }
}

TEST(SnapshotterTest, SavesTheStreamedJpegWhileSnappingAtMostOncePerInterval) {
  const std::string dir = testing::MakeTempDir() + "/snaps";
  Snapshotter snapshots(dir, nullptr);
  Activity snapping;
  snapping.snapshots = true;
  Activity not_snapping;
  const absl::Time t0 = absl::FromUnixSeconds(100);
  EXPECT_FALSE(snapshots.Offer(not_snapping, 1, t0, 1, "jpeg-1"));
  EXPECT_TRUE(snapshots.Offer(snapping, 1, t0, 2, "jpeg-2"));
  EXPECT_FALSE(
      snapshots.Offer(snapping, 1, t0 + absl::Milliseconds(500), 3, "jpeg-3"));
  EXPECT_TRUE(snapshots.Offer(snapping, 1, t0 + absl::Seconds(1), 4, "jpeg-4"));
  EXPECT_EQ(snapshots.saved(), 2);
  std::ifstream saved(dir + "/frame-19700101T000141.000Z-4.jpg",
                      std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(saved)),
                          std::istreambuf_iterator<char>());
  EXPECT_EQ(bytes, "jpeg-4");
  // A restarted pilot numbers its frames from 1 again: the earlier run's
  // pictures stay.
  Snapshotter restarted(dir, nullptr);
  EXPECT_TRUE(restarted.Offer(snapping, 1, t0 + absl::Hours(1), 4, "again"));
  std::vector<std::string> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    files.push_back(entry.path().filename().string());
  EXPECT_THAT(files, ::testing::UnorderedElementsAre(
                         "frame-19700101T000140.000Z-2.jpg",
                         "frame-19700101T000141.000Z-4.jpg",
                         "frame-19700101T010140.000Z-4.jpg"));
}

TEST(SnapshotterTest, AFolderItCannotWriteLosesTheSnapshotNotTheRun) {
  const std::string file = testing::MakeTempDir() + "/not-a-folder";
  std::ofstream(file) << "x";
  Snapshotter snapshots(file, nullptr);
  Activity snapping;
  snapping.snapshots = true;
  EXPECT_FALSE(snapshots.Offer(snapping, 0, absl::FromUnixSeconds(1), 1, "j"));
  EXPECT_EQ(snapshots.saved(), 0);
}

TEST(ClosedLoopReportTest, TheSummaryStatesEveryFigure) {
  ClosedLoopReport r;
  r.follow_frames = 1200;
  r.centred_share = 0.992;
  r.size_share = 0.521;
  r.kept_up_share = 0.99;
  r.detected_share = 0.977;
  r.mean_server_ms = 16.84;
  r.instructions.emplace_back().set_text("STOP HOVER 50s GO");
  r.hover_s = 50;
  r.hover_start_s = 127.6;
  r.hover_drift_m = 0.0004;
  EXPECT_EQ(ClosedLoopSummary(r),
            "1200 follow frames: centred 99.2 %, size within 30 % 52.1 %, "
            "kept up 99.0 %, detected 97.7 %; server 16.8 ms/frame; "
            "instructions [STOP HOVER 50s GO]; hover 50.0 s from 127.6 s, "
            "drift 0.000 m");
}

}  // namespace
}  // namespace diverlink::pilot
