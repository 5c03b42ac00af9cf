// SPDX-License-Identifier: Apache-2.0
//
// diverlink-batch, the real binary against a real diverlinkd: a recorded
// sim dive re-processed gives the results the pilot got when it played the
// same video live, frame by frame, with its progress in 10 % steps; bad
// input (a missing recording, an empty folder, an unwritable --out, an
// unreachable server, too many frames in flight) is named and fails alone;
// closing a session left by an earlier run carries its routing header.
// Also its parts: the results file's lines, the progress text, session ids
// and recording names.

#include "client/batch/batch.h"

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/batch/progress.h"
#include "client/results_log.h"
#include "client/session_stream.h"
#include "common/mutex.h"
#include "diverlink/v1/diverlink.grpc.pb.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/server_process.h"
#include "tests/slowdown.h"

namespace diverlink {
namespace {

using ::google::protobuf::util::MessageDifferencer;
using ::testing::HasSubstr;
using ::testing::Not;

const std::string kBatch =
    std::string(DIVERLINK_BINARY_DIR) + "/client/batch/diverlink-batch";
const std::string kPilot =
    std::string(DIVERLINK_BINARY_DIR) + "/client/pilot/diverlink-pilot";
const std::string kSynth =
    std::string(DIVERLINK_BINARY_DIR) + "/sim/diverlink-synth";

// The sim's signer (STOP HOVER 5 GO, 80 frames at 10 fps) as an MJPEG
// video, cut to `frames` when given.
std::string RenderedVideo(int frames = 0) {
  const std::string dir = testing::MakeTempDir();
  std::vector<std::string> args = {
      "render",
      "--scenario=" DIVERLINK_SOURCE_DIR
      "/config/scenarios/signer-stop-hover.textproto",
      "--out=" + dir + "/frames", "--video=" + dir + "/dive.avi"};
  if (frames > 0) args.push_back(absl::StrCat("--frames=", frames));
  const testing::ExitResult render =
      testing::RunToExit(kSynth, args, absl::Seconds(60));
  EXPECT_EQ(render.exit_code, 0) << render.log;
  return dir + "/dive.avi";
}

std::string WriteFile(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
  return path;
}

std::vector<client::ResultRecord> Results(const std::string& path) {
  auto records = client::ReadResults(path);
  EXPECT_TRUE(records.ok()) << records.status();
  return records.ok() ? *records : std::vector<client::ResultRecord>{};
}

// The ids of the server's live sessions.
std::vector<std::string> SessionIds(const std::string& address) {
  auto stub = v1::DiverLink::NewStub(
      grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  v1::ListSessionsRequest request;
  v1::ListSessionsResponse response;
  const grpc::Status status = stub->ListSessions(&context, request, &response);
  EXPECT_TRUE(status.ok()) << status.error_message();
  std::vector<std::string> ids;
  for (const v1::Session& s : response.sessions())
    ids.push_back(s.session_id());
  return ids;
}

// The two runs see the same frames at the same capture-time spacing; what
// must differ is when they ran: the absolute capture times and the
// server's timings.
bool SameResult(const v1::FrameResult& live, const v1::FrameResult& batch,
                std::string* why) {
  MessageDifferencer differ;
  differ.ReportDifferencesToString(why);
  const auto* result = v1::FrameResult::descriptor();
  differ.IgnoreField(result->FindFieldByName("capture_time"));
  differ.IgnoreField(result->FindFieldByName("timings"));
  differ.IgnoreField(
      v1::Instruction::descriptor()->FindFieldByName("complete_time"));
  // Boxes in pixels within 1e-3 (normalised boxes and confidences, in
  // [0, 1], within the same).
  differ.set_float_comparison(MessageDifferencer::APPROXIMATE);
  for (const google::protobuf::Descriptor* type :
       {v1::BoundingBox::descriptor(), v1::DiverDetection::descriptor(),
        v1::HandDetection::descriptor()}) {
    for (int i = 0; i < type->field_count(); ++i) {
      if (type->field(i)->cpp_type() ==
          google::protobuf::FieldDescriptor::CPPTYPE_FLOAT) {
        differ.SetFractionAndMargin(type->field(i), 0, 1e-3);
      }
    }
  }
  return differ.Compare(live, batch);
}

TEST(BatchTest, AReRunOfARecordedDiveMatchesTheLiveRunFrameByFrame) {
  if (testing::kSlowdown > 1) {
    // The live run plays a video at its own timestamps, which no setting
    // slows down: a build this much slower skips most frames, leaving too
    // few to compare. The release suite runs it.
    GTEST_SKIP() << "a video in real time under a " << testing::kSlowdown
                 << "x slower build";
  }
  const std::string video = RenderedVideo();
  const std::string dir = testing::MakeTempDir();
  // A queue deep enough that the batch's window of 2 never makes the server
  // drop a frame (the live pilot waits for each result anyway).
  auto server = testing::ServerProcess::Start(
      {"--config=" +
       WriteFile(dir + "/server.textproto", "frame_queue_size: 4\n")});
  ASSERT_TRUE(server.ok()) << server.status();
  // Settings both runs take from the same file: a batch that ignored them
  // would answer 640x480 frames with other boxes.
  const std::string config =
      WriteFile(dir + "/pilot.textproto",
                "camera { width: 320 height: 240 jpeg_quality: 80 }\n"
                "server { decoder { hold_frames: 3 } }\n");

  // The batch first: it also warms the server's models up, whose first
  // frame is slow enough to make the live run skip the next one.
  const testing::ExitResult batch = testing::RunToExit(
      kBatch,
      {"--config=" + config, "--server=" + (*server)->address(),
       "--out=" + dir + "/batch.jsonl", "--window=2", video},
      absl::Seconds(90));
  ASSERT_EQ(batch.exit_code, 0) << batch.log;
  const testing::ExitResult live = testing::RunToExit(
      kPilot,
      {"--config=" + config, "--server=" + (*server)->address(),
       "--camera=file:" + video, "--link=none", "--session_id=live",
       "--results=" + dir + "/live.jsonl", "--quiet"},
      absl::Seconds(90));
  ASSERT_EQ(live.exit_code, 0) << live.log;

  const std::vector<client::ResultRecord> live_results =
      Results(dir + "/live.jsonl");
  const std::vector<client::ResultRecord> batch_results =
      Results(dir + "/batch.jsonl");
  // Every frame of the recording, in order, each once.
  ASSERT_EQ(batch_results.size(), 80u) << batch.log;
  for (size_t i = 0; i < batch_results.size(); ++i) {
    EXPECT_EQ(batch_results[i].recording, "file:" + video);
    EXPECT_EQ(batch_results[i].frame, static_cast<int64_t>(i));
    EXPECT_EQ(batch_results[i].result.image_width(), 320u);
  }
  // A pilot held up skips recording frames (docs/pilot.md); what follows a
  // skip saw other frames before it, so only the frames before the first
  // gap can match.
  size_t prefix = 0;
  while (prefix < live_results.size() &&
         live_results[prefix].frame == static_cast<int64_t>(prefix)) {
    ++prefix;
  }
  if (prefix < 80) {
    std::printf(
        "the live run skipped recording frames from frame %zu (it fell "
        "behind real time); comparing the %zu frames before\n",
        prefix, prefix);
  }
  // A quarter of the dive: the diver tracked and the first tokens read.
  ASSERT_GE(prefix, 20u) << "the live run skipped too much to compare: "
                         << live.log;
  int events = 0;
  for (size_t i = 0; i < prefix; ++i) {
    EXPECT_EQ(live_results[i].recording, "file:" + video);
    std::string why;
    EXPECT_TRUE(
        SameResult(live_results[i].result, batch_results[i].result, &why))
        << "frame " << i << ": " << why;
    events += live_results[i].result.events_size();
  }
  // Else the comparison checked no decoding.
  EXPECT_GT(events, 0);
  std::vector<std::string> instructions;
  for (const client::ResultRecord& r : batch_results) {
    if (r.result.has_instruction()) {
      instructions.push_back(r.result.instruction().text());
    }
  }
  EXPECT_FALSE(instructions.empty())
      << "the diver signs STOP HOVER 5 GO, and nothing was decoded";

  // The progress, not on a terminal: a line per 10 % up to every frame.
  for (int step = 1; step <= 10; ++step) {
    EXPECT_THAT(batch.log,
                HasSubstr(absl::StrFormat("%s: %d%%  %d/80 frames", video,
                                          10 * step, 8 * step)));
  }
  EXPECT_THAT(batch.log, Not(HasSubstr("\r")));
  EXPECT_THAT(batch.log, HasSubstr(absl::StrCat(video,
                                                ": 80 frames, 80 "
                                                "results, diver in ")));
  EXPECT_THAT(batch.log, HasSubstr("1 of 1 recordings re-processed"));
  // The batch's session is closed; the pilot's waits for its robot.
  EXPECT_THAT(SessionIds((*server)->address()), ::testing::ElementsAre("live"));
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

TEST(BatchTest, ABadRecordingIsNamedAndTheOthersStillRun) {
  const std::string video = RenderedVideo(20);
  const std::string dir = testing::MakeTempDir();
  const std::string empty = testing::MakeTempDir();
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  const testing::ExitResult batch = testing::RunToExit(
      kBatch,
      {"--server=" + (*server)->address(), "--out=" + dir + "/out.jsonl",
       dir + "/missing.avi", video, empty},
      absl::Seconds(90));
  EXPECT_EQ(batch.exit_code, 1) << batch.log;
  EXPECT_THAT(batch.log, HasSubstr(dir + "/missing.avi"));
  EXPECT_THAT(batch.log, HasSubstr("no such file or folder"));
  EXPECT_THAT(batch.log, HasSubstr("no images in " + empty));
  EXPECT_THAT(batch.log, HasSubstr("1 of 3 recordings re-processed"));
  // The good one's results, whole.
  const std::vector<client::ResultRecord> results = Results(dir + "/out.jsonl");
  ASSERT_EQ(results.size(), 20u) << batch.log;
  for (size_t i = 0; i < results.size(); ++i) {
    EXPECT_EQ(results[i].recording, "file:" + video);
    EXPECT_EQ(results[i].frame, static_cast<int64_t>(i));
  }
  EXPECT_THAT(SessionIds((*server)->address()), ::testing::IsEmpty());
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// As the pilot does: an image that cannot be decoded is named and skipped,
// leaving a gap in the frame numbers, and the rest plays on.
TEST(BatchTest, AnUnreadableImageOfAFolderIsSkippedWithAWarning) {
  const std::string video = RenderedVideo(5);
  const std::string frames = video.substr(0, video.rfind('/')) + "/frames";
  WriteFile(frames + "/000002.jpg", "truncated");
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string out = testing::MakeTempDir() + "/out.jsonl";
  const testing::ExitResult batch = testing::RunToExit(
      kBatch,
      {"--server=" + (*server)->address(), "--out=" + out, "dir:" + frames},
      absl::Seconds(30));
  EXPECT_EQ(batch.exit_code, 0) << batch.log;
  EXPECT_THAT(batch.log, HasSubstr("cannot decode " + frames + "/000002.jpg"));
  EXPECT_THAT(batch.log, HasSubstr("1 unreadable image(s) skipped"));
  std::vector<int64_t> numbers;
  for (const client::ResultRecord& r : Results(out)) {
    EXPECT_EQ(r.recording, "dir:" + frames);
    numbers.push_back(r.frame);
  }
  EXPECT_THAT(numbers, ::testing::ElementsAre(0, 1, 3, 4));
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// diverlink-batch with no server to reach: port 1 is tcpmux, which nothing
// here serves.
testing::ExitResult BatchWithoutAServer(const std::string& out) {
  return testing::RunToExit(kBatch,
                            {"--server=127.0.0.1:1", "--connect_timeout=1s",
                             "--out=" + out, RenderedVideo(5)},
                            absl::Seconds(30));
}

// The results file is opened before the server is reached: here the server
// cannot be, and the error is still the file's.
TEST(BatchTest, AnUnwritableOutStopsItBeforeAnySessionOpens) {
  const std::string out = testing::MakeTempDir() + "/no/such/dir/out.jsonl";
  const testing::ExitResult batch = BatchWithoutAServer(out);
  EXPECT_EQ(batch.exit_code, 2) << batch.log;
  EXPECT_THAT(batch.log, HasSubstr("cannot open " + out + " for writing"));
  EXPECT_THAT(batch.log, Not(HasSubstr("cannot reach")));
}

TEST(BatchTest, AnUnreachableServerIsNamed) {
  const testing::ExitResult batch =
      BatchWithoutAServer(testing::MakeTempDir() + "/out.jsonl");
  EXPECT_EQ(batch.exit_code, 2) << batch.log;
  EXPECT_THAT(batch.log, HasSubstr("cannot reach diverlinkd at 127.0.0.1:1"));
}

// A DiverLink service that resumes every session it is asked to open, as
// a server holding an earlier run's session does, and records the routing
// header of each CloseSession: what a front proxy hashes to pick the
// replica that holds the session.
class ResumingService final : public v1::DiverLink::Service {
 public:
  grpc::Status StreamSession(
      grpc::ServerContext*,
      grpc::ServerReaderWriter<v1::StreamSessionResponse,
                               v1::StreamSessionRequest>* stream) override {
    v1::StreamSessionRequest request;
    if (!stream->Read(&request)) return grpc::Status::OK;
    v1::StreamSessionResponse response;
    response.mutable_opened()->set_resumed(true);
    stream->Write(response);
    while (stream->Read(&request)) {
    }
    return grpc::Status::OK;
  }

  grpc::Status CloseSession(grpc::ServerContext* context,
                            const v1::CloseSessionRequest* request,
                            google::protobuf::Empty*) override {
    const auto header =
        context->client_metadata().find(client::kSessionIdHeader);
    MutexLock lock(&mutex_);
    closes_.push_back(
        {request->name(),
         header == context->client_metadata().end()
             ? "(none)"
             : std::string(header->second.data(), header->second.size())});
    return grpc::Status::OK;
  }

  // (name, routing header) of each CloseSession, in order.
  std::vector<std::pair<std::string, std::string>> closes() {
    MutexLock lock(&mutex_);
    return closes_;
  }

 private:
  Mutex mutex_;
  std::vector<std::pair<std::string, std::string>> closes_;
};

// A session left by an earlier run is closed before the batch opens its
// own, and the close carries the session's routing header, as every
// session-scoped call must: behind Envoy, a close without it lands on a
// random replica, which does not hold the session.
TEST(BatchTest, ClosingAnEarlierRunsSessionIsRoutedToItsReplica) {
  const std::string video = RenderedVideo(2);
  ResumingService service;
  testing::InProcessServer served = testing::ServeInProcess(service);
  ASSERT_NE(served.server, nullptr);
  const std::string out = testing::MakeTempDir() + "/out.jsonl";
  const testing::ExitResult batch = testing::RunToExit(
      kBatch, {"--server=" + served.address, "--out=" + out, video},
      absl::Seconds(60));
  served.server->Shutdown();
  // The fake resumes the reopened session too, so the run fails, saying so.
  EXPECT_EQ(batch.exit_code, 1) << batch.log;
  EXPECT_THAT(batch.log, HasSubstr("keeps resuming an earlier session"));
  const std::string id = batch::SessionIdFor("batch", "file:" + video, 1);
  EXPECT_THAT(service.closes(),
              ::testing::ElementsAre(std::pair("sessions/" + id, id)));
}

// A window wider than the server's queue (1 by default) makes it drop
// frames, which would leave holes in the results: the run fails, saying
// what to change, and keeps what it wrote.
TEST(BatchTest, MoreFramesInFlightThanTheServerQueuesFailNamingTheFix) {
  const std::string video = RenderedVideo(40);
  const std::string out = testing::MakeTempDir() + "/out.jsonl";
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  // The whole recording at once, faster than the server can take it.
  const testing::ExitResult batch =
      testing::RunToExit(kBatch,
                         {"--server=" + (*server)->address(), "--out=" + out,
                          "--window=40", video},
                         absl::Seconds(60));
  EXPECT_EQ(batch.exit_code, 1) << batch.log;
  EXPECT_THAT(batch.log, HasSubstr(video + ": frame "));
  EXPECT_THAT(batch.log, HasSubstr("lower --window"));
  const std::vector<client::ResultRecord> results = Results(out);
  EXPECT_FALSE(results.empty());
  EXPECT_LT(results.size(), 40u);
  EXPECT_THAT(SessionIds((*server)->address()), ::testing::IsEmpty());
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

TEST(ResultsLogTest, ALineReadsBackAsWritten) {
  v1::FrameResult result;
  result.set_sequence(12);
  v1::DiverDetection* diver = result.add_divers();
  diver->mutable_box()->set_x_min(10.25f);
  diver->set_track_id(3);
  result.mutable_instruction()->set_text("STOP HOVER 5s GO");
  const std::string line =
      client::ResultLine("dir:frames/\"quoted\"", 0, result);
  EXPECT_THAT(line, ::testing::StartsWith(
                        R"({"recording":"dir:frames/\"quoted\"","frame":0,)"
                        R"("result":{"sequence":"12",)"));
  EXPECT_THAT(line, HasSubstr(R"("track_id":3)"));  // The proto's names.
  auto back = client::ParseResultLine(line);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->recording, "dir:frames/\"quoted\"");
  EXPECT_EQ(back->frame, 0);
  EXPECT_TRUE(MessageDifferencer::Equals(back->result, result));

  EXPECT_FALSE(client::ParseResultLine("{\"frame\":1,\"result\":{}}").ok());
  EXPECT_FALSE(
      client::ParseResultLine(R"({"recording":"x","frame":1.5,"result":{}})")
          .ok());
  EXPECT_FALSE(client::ParseResultLine("not json").ok());
}

TEST(ResultsLogTest, ABadLineIsNamedByFileAndNumber) {
  const std::string path = testing::MakeTempDir() + "/results.jsonl";
  WriteFile(path, client::ResultLine("file:a.avi", 0, v1::FrameResult()) +
                      "\n{\"recording\":\"file:a.avi\"}\n");
  auto records = client::ReadResults(path);
  EXPECT_EQ(records.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(records.status().message()),
              HasSubstr(path + ":2: "));
  EXPECT_EQ(client::ReadResults(path + ".none").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(ProgressTest, OffATerminalALinePerTenPercentUpToTheEnd) {
  const absl::Time t0 = absl::FromUnixSeconds(1000);
  batch::Progress progress("dive.mp4", 80, /*tty=*/false, t0);
  std::string text;
  for (int done = 1; done <= 80; ++done) {
    text += progress.Update(done, t0 + absl::Milliseconds(50 * done));
  }
  text += progress.Finish(80, t0 + absl::Seconds(4));
  std::vector<std::string> lines = absl::StrSplit(text, '\n');
  ASSERT_EQ(lines.size(), 11u) << text;  // Ten lines and the last newline.
  EXPECT_EQ(lines[0], "dive.mp4: 10%  8/80 frames  20.0 fps  ETA 4 s");
  EXPECT_EQ(lines[3], "dive.mp4: 40%  32/80 frames  20.0 fps  ETA 3 s");
  EXPECT_EQ(lines[9], "dive.mp4: 100%  80/80 frames  20.0 fps  ETA 0 s");
}

TEST(ProgressTest, OnATerminalOneBarRedrawnInPlace) {
  const absl::Time t0 = absl::FromUnixSeconds(1000);
  batch::Progress progress("dive.mp4", 80, /*tty=*/true, t0);
  EXPECT_EQ(progress.Update(36, t0 + absl::Seconds(1.5)),
            "\rdive.mp4 [#########...........]  45%  36/80 frames  24.0 fps  "
            "ETA 2 s\x1b[K");
  // At most ten redraws a second, but always the last frame.
  EXPECT_EQ(progress.Update(37, t0 + absl::Seconds(1.55)), "");
  EXPECT_THAT(progress.Update(80, t0 + absl::Seconds(1.56)),
              HasSubstr("[####################] 100%  80/80 frames"));
  EXPECT_EQ(progress.Update(80, t0 + absl::Seconds(2)), "");  // Not twice.
  EXPECT_EQ(progress.Finish(80, t0 + absl::Seconds(1.57)), "\n");
}

TEST(ProgressTest, AnUnknownLengthShowsTheCountAndTheRate) {
  const absl::Time t0 = absl::FromUnixSeconds(1000);
  batch::Progress progress("cam.mkv", std::nullopt, /*tty=*/false, t0);
  std::string text;
  for (int done = 1; done <= 250; ++done) {
    text += progress.Update(done, t0 + absl::Milliseconds(100 * done));
  }
  text += progress.Finish(250, t0 + absl::Seconds(25));
  EXPECT_EQ(text,
            "cam.mkv: 100 frames  10.0 fps\n"
            "cam.mkv: 200 frames  10.0 fps\n"
            "cam.mkv: 250 frames  10.0 fps\n");
}

TEST(BatchNamesTest, RecordingsAndSessionIds) {
  const std::string dir = testing::MakeTempDir();
  const std::string video = WriteFile(dir + "/my dive.avi", "x");
  EXPECT_EQ(batch::RecordingSource(video).value_or(""), "file:" + video);
  EXPECT_EQ(batch::RecordingSource("file:" + video).value_or(""),
            "file:" + video);
  EXPECT_EQ(batch::RecordingSource(dir).value_or(""), "dir:" + dir);
  EXPECT_EQ(batch::RecordingSource("dir:" + dir).value_or(""), "dir:" + dir);
  EXPECT_EQ(batch::RecordingSource(dir + "/none.avi").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(batch::RecordingSource("device:0").status().code(),
            absl::StatusCode::kInvalidArgument);

  EXPECT_EQ(batch::SessionIdFor("batch", "file:" + video, 1),
            "batch-my_dive.avi-1");
  EXPECT_EQ(batch::SessionIdFor("batch", "dir:footage/day 2/", 3),
            "batch-day_2-3");
  const std::string id =
      batch::SessionIdFor("batch", "file:" + std::string(300, 'a'), 12);
  EXPECT_EQ(id.size(), 128u);
  EXPECT_THAT(id, ::testing::EndsWith("a-12"));
}

}  // namespace
}  // namespace diverlink
