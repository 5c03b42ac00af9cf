// SPDX-License-Identifier: Apache-2.0
//
// The real diverlinkd on a loopback port, driven over gRPC: the six test
// instructions, every bad input of the spine issue, session resume,
// take-over, caps, expiry, watching, the console RPCs, health, reflection,
// start-up errors and graceful shutdown.

#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/connection.h"
#include "client/scripted_session.h"
#include "client/session_stream.h"
#include "common/proto_time.h"
#include "diverlink/v1/diverlink.grpc.pb.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/time_util.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpc/reflection/v1alpha/reflection.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "perception/gesture_vote.h"
#include "sim/renderer.h"
#include "sim/simulation.h"
#include "tests/server_process.h"
#include "tests/slowdown.h"

namespace diverlink {
namespace {

using client::SessionStream;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::Not;

constexpr int kGrpcInvalidArgument = 3;

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

v1::GestureToken Pair(v1::Gesture l, v1::Gesture r) {
  v1::GestureToken t;
  t.set_left(l);
  t.set_right(r);
  return t;
}

// Frames that hold each token `hold` frames with one empty frame before it.
class FrameMaker {
 public:
  explicit FrameMaker(uint64_t first_sequence = 1)
      : sequence_(first_sequence) {}
  v1::Frame Next(const v1::GestureToken* token) {
    v1::Frame f;
    f.set_sequence(sequence_++);
    *f.mutable_capture_time() =
        google::protobuf::util::TimeUtil::MillisecondsToTimestamp(
            1'800'000'000'000 + static_cast<int64_t>(sequence_) * 100);
    if (token) *f.mutable_client_token() = *token;
    return f;
  }
  std::vector<v1::Frame> Sign(const std::vector<v1::GestureToken>& tokens,
                              int hold) {
    std::vector<v1::Frame> out;
    for (const v1::GestureToken& t : tokens) {
      out.push_back(Next(nullptr));
      for (int i = 0; i < hold; ++i) out.push_back(Next(&t));
    }
    return out;
  }
  uint64_t next_sequence() const { return sequence_; }

 private:
  uint64_t sequence_;
};

const v1::GestureToken kStop = Pair(v1::GESTURE_ZERO, v1::GESTURE_ZERO);
const v1::GestureToken kHover = Pair(v1::GESTURE_FIVE, v1::GESTURE_FIVE);
const v1::GestureToken kNum5 = Pair(v1::GESTURE_OK, v1::GESTURE_FIVE);
const v1::GestureToken kGo = Pair(v1::GESTURE_OK, v1::GESTURE_OK);

std::string Jpeg(int width, int height) {
  cv::Mat img(height, width, CV_8UC3);
  cv::randu(img, 0, 255);
  cv::GaussianBlur(img, img, cv::Size(5, 5), 2);
  std::vector<uchar> buf;
  cv::imencode(".jpg", img, buf);
  return std::string(buf.begin(), buf.end());
}

std::string Png(int width, int height) {
  cv::Mat img(height, width, CV_8UC1, cv::Scalar(90));
  std::vector<uchar> buf;
  cv::imencode(".png", img, buf);
  return std::string(buf.begin(), buf.end());
}

// DIVERLINK_TEST_TRANSPORT picks how ServerTest reaches its server:
// unset, plaintext; "tls", TLS with a throwaway CA (tests/tls/make-certs.sh);
// "mtls", mutual TLS with every call carrying an admin token.
class ServerTest : public ::testing::Test {
 protected:
  // A server that does not start fails every test with the reason: an
  // assertion here would only skip them.
  static void SetUpTestSuite() {
    dir_ = new std::string(testing::MakeTempDir());
    connection_ = new client::ConnectionOptions();
    absl::StatusOr<std::unique_ptr<testing::ServerProcess>> server =
        StartServer();
    if (server.ok()) {
      server_ = server->release();
      connection_->address = server_->address();
    } else {
      startup_error_ = new std::string(server.status().ToString());
    }
  }
  static absl::StatusOr<std::unique_ptr<testing::ServerProcess>> StartServer() {
    // A config file sets what has no flag, so the file path is tested too.
    WriteFile(*dir_ + "/diverlinkd.textproto",
              "max_frame_bytes: 65536\n"
              "watch_queue_size: 4\n"
              "session_ttl { seconds: 30 }\n");
    std::vector<std::string> args = {
        "--config=" + *dir_ + "/diverlinkd.textproto", "--max_sessions=50"};
    const char* transport = std::getenv("DIVERLINK_TEST_TRANSPORT");
    const std::string mode = transport == nullptr ? "" : transport;
    if (mode == "tls" || mode == "mtls") {
      if (std::system(absl::StrCat(DIVERLINK_SOURCE_DIR,
                                   "/tests/tls/make-certs.sh ", *dir_,
                                   " > /dev/null")
                          .c_str()) != 0) {
        return absl::InternalError("tests/tls/make-certs.sh failed");
      }
      args.push_back("--tls_cert=" + *dir_ + "/server.pem");
      args.push_back("--tls_key=" + *dir_ + "/server.key");
      connection_->tls_ca_file = *dir_ + "/ca.pem";
    }
    if (mode == "mtls") {
      args.push_back("--tls_client_ca=" + *dir_ + "/ca.pem");
      connection_->tls_cert_file = *dir_ + "/client.pem";
      connection_->tls_key_file = *dir_ + "/client.key";
      const std::string access = *dir_ + "/access.textproto";
      WriteFile(access,
                "credential { identity: \"ci\" role: ADMIN token: "
                "\"integration-admin-token-7c1e\" }\n");
      if (chmod(access.c_str(), 0600) != 0)
        return absl::InternalError(absl::StrCat("chmod ", access));
      WriteFile(*dir_ + "/admin.token", "integration-admin-token-7c1e\n");
      args.push_back("--access_file=" + access);
      connection_->token_file = *dir_ + "/admin.token";
    } else if (!mode.empty() && mode != "tls") {
      return absl::InvalidArgumentError(absl::StrCat(
          "DIVERLINK_TEST_TRANSPORT: \"", mode, "\" is not tls or mtls"));
    }
    return testing::ServerProcess::Start(args);
  }
  static void TearDownTestSuite() {
    if (server_ != nullptr) {
      EXPECT_EQ(server_->Stop(), 0) << server_->Log();
    }
    delete server_;
    server_ = nullptr;
    delete startup_error_;
    startup_error_ = nullptr;
    delete connection_;
    delete dir_;
  }

  // A channel to the suite's server, over its transport.
  static std::shared_ptr<grpc::Channel> Channel(
      grpc::ChannelArguments args = grpc::ChannelArguments()) {
    auto channel = client::OpenChannel(*connection_, std::move(args));
    EXPECT_TRUE(channel.ok()) << channel.status();
    return *channel;
  }

  void SetUp() override {
    ASSERT_EQ(startup_error_, nullptr) << "diverlinkd: " << *startup_error_;
    channel_ = Channel();
    stub_ = v1::DiverLink::NewStub(channel_);
  }

  std::unique_ptr<SessionStream> Open(const std::string& id, int hold = 10,
                                      bool take_over = false) {
    v1::OpenSession open;
    open.set_session_id(id);
    open.mutable_robot()->set_robot_id("aqua-test");
    open.mutable_decoder()->set_hold_frames(static_cast<uint32_t>(hold));
    open.set_take_over(take_over);
    auto s = SessionStream::Open(*stub_, open, absl::Seconds(60));
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? *std::move(s) : nullptr;
  }

  // Sends frames one by one; returns the instruction texts emitted.
  std::vector<std::string> SendAll(SessionStream& s,
                                   const std::vector<v1::Frame>& frames) {
    std::vector<std::string> texts;
    for (const v1::Frame& f : frames) {
      auto r = s.Send(f);
      EXPECT_TRUE(r.ok()) << r.status();
      if (!r.ok()) break;
      EXPECT_EQ(r->sequence(), f.sequence());
      EXPECT_EQ(r->status().code(), 0) << r->status().message();
      if (r->has_instruction()) texts.push_back(r->instruction().text());
    }
    return texts;
  }

  // Signs HOVER after a STOP the session took: no abandonment on the way,
  // and STOP HOVER is half-signed at the end.
  void ExpectHoverJoinsStop(SessionStream& s, FrameMaker& maker) {
    absl::StatusOr<v1::FrameResult> r;
    for (const v1::Frame& f : maker.Sign({kHover}, 3)) {
      r = s.Send(f);
      ASSERT_TRUE(r.ok()) << r.status();
      for (const v1::DecoderEvent& e : r->events()) {
        EXPECT_NE(e.kind(), v1::DecoderEvent::INSTRUCTION_ABANDONED)
            << e.partial_text();
      }
    }
    ASSERT_EQ(r->decoder().accepted_tokens_size(), 2);
    EXPECT_EQ(r->decoder().accepted_tokens(1).name(), "HOVER");
  }

  // A watch of session `id` whose first message (the session) was read.
  struct Watch {
    std::unique_ptr<grpc::ClientContext> context;
    std::unique_ptr<grpc::ClientReader<v1::WatchSessionResponse>> reader;
    v1::WatchSessionResponse first;
  };
  // A watch on `stub` (default: the fixture's channel).
  Watch StartWatch(const std::string& id, v1::DiverLink::Stub* stub = nullptr,
                   const v1::PreviewOptions* preview = nullptr) {
    if (stub == nullptr) stub = stub_.get();
    Watch w;
    w.context = std::make_unique<grpc::ClientContext>();
    w.context->set_deadline(
        absl::ToChronoTime(absl::Now() + absl::Seconds(60)));
    v1::WatchSessionRequest req;
    req.set_name("sessions/" + id);
    if (preview != nullptr) *req.mutable_preview() = *preview;
    w.reader = stub->WatchSession(w.context.get(), req);
    EXPECT_TRUE(w.reader->Read(&w.first)) << "watch of " << id;
    return w;
  }

  grpc::Status GetSession(const std::string& id, v1::Session* out) {
    grpc::ClientContext ctx;
    ctx.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(10)));
    v1::GetSessionRequest req;
    req.set_name("sessions/" + id);
    return stub_->GetSession(&ctx, req, out);
  }

  static std::string* dir_;
  static testing::ServerProcess* server_;
  static std::string* startup_error_;  // Null once the server runs.
  static client::ConnectionOptions* connection_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::DiverLink::Stub> stub_;
};

std::string* ServerTest::dir_ = nullptr;
testing::ServerProcess* ServerTest::server_ = nullptr;
std::string* ServerTest::startup_error_ = nullptr;
client::ConnectionOptions* ServerTest::connection_ = nullptr;

TEST_F(ServerTest, SixInstructionsComeBackStructuredAndInOrder) {
  auto stream = Open("six");
  ASSERT_NE(stream, nullptr);
  EXPECT_FALSE(stream->opened().resumed());
  EXPECT_EQ(stream->opened().session().name(), "sessions/six");
  EXPECT_EQ(stream->opened().session().decoder_config().grammar_name(),
            "default");

  client::ScriptOptions options;
  const std::vector<v1::Frame> frames =
      client::ScriptFrames(client::SixTestInstructions(), options);
  // Pipelined: all frames go out before results are read; each still gets
  // exactly one result, in order.
  std::thread writer([&] {
    for (const v1::Frame& f : frames) ASSERT_TRUE(stream->Write(f));
  });
  std::vector<v1::Instruction> instructions;
  for (const v1::Frame& f : frames) {
    v1::FrameResult r;
    ASSERT_TRUE(stream->Read(r));
    ASSERT_EQ(r.sequence(), f.sequence());
    ASSERT_EQ(r.status().code(), 0) << r.status().message();
    if (r.has_instruction()) instructions.push_back(r.instruction());
  }
  writer.join();
  EXPECT_TRUE(stream->Finish().ok());

  std::vector<std::string> texts;
  for (const auto& i : instructions) texts.push_back(i.text());
  EXPECT_THAT(texts, ElementsAre("STOP HOVER 50s GO", "CONTD SNAP 20s GO",
                                 "CONTD PARAM 3 DECREASE GO", "STOP EXEC 1 GO",
                                 "STOP EXEC 2 AND SNAP GO",
                                 "STOP SNAP 50s AND FOLLOW GO"));
  ASSERT_EQ(instructions.size(), 6u);
  for (size_t i = 0; i < instructions.size(); ++i) {
    EXPECT_EQ(instructions[i].instruction_id(), i + 1);
  }
  const v1::Instruction& hover = instructions[0];
  EXPECT_EQ(hover.kind(), "STOP");
  ASSERT_EQ(hover.clauses_size(), 1);
  EXPECT_EQ(hover.clauses(0).task(), "HOVER");
  EXPECT_EQ(hover.clauses(0).duration().seconds(), 50);
  EXPECT_EQ(hover.tokens_size(), 4);
  const v1::Instruction& param = instructions[2];
  EXPECT_EQ(param.kind(), "CONTD");
  EXPECT_EQ(param.clauses(0).parameter(), 3);
  EXPECT_EQ(param.clauses(0).action(), "DECREASE");
  const v1::Instruction& exec = instructions[4];
  ASSERT_EQ(exec.clauses_size(), 2);
  EXPECT_EQ(exec.clauses(0).argument_case(), v1::Clause::kProgram);
  EXPECT_EQ(exec.clauses(0).program(), 2);
  EXPECT_EQ(exec.clauses(1).task(), "SNAP");
  EXPECT_FALSE(exec.clauses(1).has_duration());
}

TEST_F(ServerTest, BadFramesGetTheirErrorAndTheSessionCarriesOn) {
  auto stream = Open("bad-frames", 3);
  ASSERT_NE(stream, nullptr);
  FrameMaker maker;
  ASSERT_THAT(SendAll(*stream, maker.Sign({kStop}, 3)), IsEmpty());

  // Two frames of HOVER, then bad frames, then the third HOVER frame: bad
  // frames are not frames of anything, so the hold goes on.
  ASSERT_THAT(SendAll(*stream, {maker.Next(&kHover), maker.Next(&kHover)}),
              IsEmpty());
  struct Bad {
    const char* what;
    v1::Frame frame;
    const char* message;
  };
  std::vector<Bad> bad;
  {
    v1::Frame f = maker.Next(&kHover);
    f.mutable_client_token()->set_left(static_cast<v1::Gesture>(42));
    bad.push_back({"unknown gesture", f, "unknown gesture 42"});
  }
  {
    v1::Frame f = maker.Next(&kHover);
    f.mutable_image()->set_encoding(v1::Image::JPEG);
    f.mutable_image()->set_data("this is not a jpeg at all");
    bad.push_back({"undecodable image", f, "image:"});
  }
  {
    v1::Frame f = maker.Next(&kHover);
    f.mutable_image()->set_encoding(v1::Image::JPEG);
    f.mutable_image()->set_data(std::string(70000, 'x'));
    bad.push_back({"oversized frame", f, "exceeds max_frame_bytes 65536"});
  }
  {
    v1::Frame f = maker.Next(&kHover);
    f.mutable_image()->set_encoding(v1::Image::PNG);
    f.mutable_image()->set_data(Png(5000, 4));
    bad.push_back({"image beyond the size limit", f, "5000"});
  }
  {
    v1::Frame f = maker.Next(&kHover);
    f.mutable_image()->set_encoding(v1::Image::BGR8);
    f.mutable_image()->set_width(64);
    f.mutable_image()->set_height(64);
    f.mutable_image()->set_data(std::string(100, '\0'));
    bad.push_back({"short raw image", f, "image:"});
  }
  {
    v1::Frame f = maker.Next(&kHover);
    f.mutable_image()->set_encoding(static_cast<v1::Image::Encoding>(9));
    f.mutable_image()->set_data("x");
    bad.push_back({"unknown encoding", f, "image.encoding"});
  }
  {
    v1::Frame f = maker.Next(&kHover);
    f.mutable_capture_time()->set_seconds(INT64_MAX);
    bad.push_back(
        {"capture time past year 9999", f, "is not a valid timestamp"});
  }
  {
    v1::Frame f = maker.Next(&kHover);
    f.set_sequence(2);  // Long accepted already.
    bad.push_back(
        {"out of sequence", f, "is not after the last accepted frame"});
  }
  for (const Bad& b : bad) {
    auto r = stream->Send(b.frame);
    ASSERT_TRUE(r.ok()) << b.what << ": " << r.status();
    EXPECT_EQ(r->sequence(), b.frame.sequence()) << b.what;
    EXPECT_EQ(r->status().code(), kGrpcInvalidArgument) << b.what;
    EXPECT_THAT(r->status().message(), HasSubstr(b.message)) << b.what;
    // The decoder is where it was: STOP accepted, HOVER held 2 of 3.
    EXPECT_EQ(r->decoder().state(), "SWITCH") << b.what;
    EXPECT_EQ(r->decoder().held_token().name(), "HOVER") << b.what;
    EXPECT_EQ(r->decoder().held_frames(), 2u) << b.what;
    EXPECT_THAT(r->events(), IsEmpty()) << b.what;
  }
  auto third = stream->Send(maker.Next(&kHover));
  ASSERT_TRUE(third.ok());
  ASSERT_EQ(third->events_size(), 1);
  EXPECT_EQ(third->events(0).kind(), v1::DecoderEvent::TOKEN_ACCEPTED);
  EXPECT_EQ(third->events(0).token().name(), "HOVER");
  EXPECT_THAT(SendAll(*stream, maker.Sign({kNum5, kGo}, 3)),
              ElementsAre("STOP HOVER 50s GO"));

  v1::Session session;
  ASSERT_TRUE(GetSession("bad-frames", &session).ok());
  EXPECT_EQ(session.stats().frames_rejected(), bad.size());
  EXPECT_EQ(session.stats().instructions_emitted(), 1u);
}

// NTP correcting a robot's clock by an hour must not freeze the session:
// its clock runs on from where it was, so a partial instruction is still
// abandoned after the timeout of frames that follow.
TEST_F(ServerTest, AClockSteppedBackKeepsTheSessionsTimeRunning) {
  v1::OpenSession open;
  open.set_session_id("clock-step");
  open.mutable_decoder()->set_hold_frames(3);
  ToProto(absl::Seconds(2), *open.mutable_decoder()->mutable_abandon_timeout());
  auto opened = SessionStream::Open(*stub_, open, absl::Seconds(60));
  ASSERT_TRUE(opened.ok()) << opened.status();
  SessionStream& stream = **opened;
  FrameMaker maker;
  ASSERT_THAT(SendAll(stream, maker.Sign({kStop}, 3)), IsEmpty());

  // Frames an hour earlier, 100 ms apart, for 3 s: past the 2 s timeout.
  const absl::Time stepped_back =
      absl::FromUnixMillis(1'800'000'000'000) - absl::Hours(1);
  std::vector<std::string> abandoned;
  for (int i = 0; i < 30; ++i) {
    v1::Frame f = maker.Next(nullptr);
    ToProto(stepped_back + absl::Milliseconds(100 * i),
            *f.mutable_capture_time());
    auto r = stream.Send(f);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status().code(), 0) << r->status().message();
    // The result still carries the frame's own capture time.
    EXPECT_EQ(FromProto(r->capture_time()), FromProto(f.capture_time()));
    for (const v1::DecoderEvent& e : r->events()) {
      if (e.kind() == v1::DecoderEvent::INSTRUCTION_ABANDONED) {
        abandoned.push_back(absl::StrCat(i, ": ", e.partial_text()));
      }
    }
  }
  // Abandoned once more than 2 s of the new clock have passed since STOP:
  // the first two stepped-back frames (one alone is not yet a step) take
  // STOP's last frame's session time, so frame 22 is the first past 2 s.
  EXPECT_THAT(abandoned, ElementsAre("22: STOP"));
}

// One frame stamped behind the rest (a driver's zero timestamp, once) is
// not a step of the robot's clock: it takes the last frame's time, and the
// frames after it keep theirs. Re-based on it, they would be 56 years
// ahead, and the partial instruction abandoned.
TEST_F(ServerTest, OneFrameStampedInThePastIsHeldNotFollowed) {
  auto stream = Open("clock-outlier", 3);
  ASSERT_NE(stream, nullptr);
  FrameMaker maker;
  ASSERT_THAT(SendAll(*stream, maker.Sign({kStop}, 3)), IsEmpty());
  v1::Frame zero = maker.Next(nullptr);
  zero.mutable_capture_time()->Clear();  // 1970-01-01.
  ASSERT_THAT(SendAll(*stream, {zero}), IsEmpty());
  ExpectHoverJoinsStop(*stream, maker);
}

// One frame stamped far ahead (a garbage timestamp years on) is held at
// the last frame's time too; followed, it would abandon the partial
// instruction. Two in a row are a step forward of the robot's clock, and
// the session's clock follows it.
TEST_F(ServerTest, OneFrameStampedFarAheadIsHeldTwoAreFollowed) {
  auto stream = Open("clock-ahead", 3);
  ASSERT_NE(stream, nullptr);
  FrameMaker maker;
  ASSERT_THAT(SendAll(*stream, maker.Sign({kStop}, 3)), IsEmpty());
  const auto years_ahead = [&maker] {
    v1::Frame f = maker.Next(nullptr);
    ToProto(absl::FromCivil(absl::CivilSecond(2090, 1, 1, 0, 0, 0),
                            absl::UTCTimeZone()),
            *f.mutable_capture_time());
    return f;
  };
  absl::StatusOr<v1::FrameResult> r = stream->Send(years_ahead());
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->status().code(), 0) << r->status().message();
  EXPECT_THAT(r->events(), IsEmpty());
  ASSERT_NO_FATAL_FAILURE(ExpectHoverJoinsStop(*stream, maker));

  // Two frames far ahead: the clock steps forward with them, past the
  // decoder's 30 s abandon timeout, and the partial instruction goes.
  r = stream->Send(years_ahead());
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_THAT(r->events(), IsEmpty());
  r = stream->Send(years_ahead());
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->events_size(), 1);
  EXPECT_EQ(r->events(0).kind(), v1::DecoderEvent::INSTRUCTION_ABANDONED);
  EXPECT_EQ(r->events(0).partial_text(), "STOP HOVER");
}

TEST_F(ServerTest, RealImagesAreDecodedWithTheirSize) {
  auto stream = Open("images");
  ASSERT_NE(stream, nullptr);
  FrameMaker maker;
  v1::Frame f = maker.Next(nullptr);
  f.mutable_image()->set_encoding(v1::Image::JPEG);
  f.mutable_image()->set_data(Jpeg(160, 120));
  auto r = stream->Send(f);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status().code(), 0) << r->status().message();
  EXPECT_EQ(r->image_width(), 160u);
  EXPECT_EQ(r->image_height(), 120u);

  v1::Frame raw = maker.Next(nullptr);
  raw.mutable_image()->set_encoding(v1::Image::GRAY8);
  raw.mutable_image()->set_width(30);
  raw.mutable_image()->set_height(20);
  raw.mutable_image()->set_stride(32);
  raw.mutable_image()->set_data(std::string(32 * 20, '\x40'));
  r = stream->Send(raw);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status().code(), 0) << r->status().message();
  EXPECT_EQ(r->image_width(), 30u);
}

TEST_F(ServerTest, ReconnectWithinTtlResumesTheHalfSignedInstruction) {
  FrameMaker maker;
  {
    auto stream = Open("resume", 3);
    ASSERT_NE(stream, nullptr);
    ASSERT_THAT(SendAll(*stream, maker.Sign({kStop, kHover}, 3)), IsEmpty());
    ASSERT_TRUE(stream->Finish().ok());
  }
  v1::Session detached;
  ASSERT_TRUE(GetSession("resume", &detached).ok());
  EXPECT_EQ(detached.state(), v1::Session::DETACHED);
  EXPECT_TRUE(detached.has_expire_time());

  auto stream = Open("resume", 3);
  ASSERT_NE(stream, nullptr);
  EXPECT_TRUE(stream->opened().resumed());
  const v1::DecoderState& state = stream->opened().session().decoder();
  ASSERT_EQ(state.accepted_tokens_size(), 2);
  EXPECT_EQ(state.accepted_tokens(0).name(), "STOP");
  EXPECT_EQ(state.accepted_tokens(1).name(), "HOVER");
  EXPECT_THAT(SendAll(*stream, maker.Sign({kNum5, kGo}, 3)),
              ElementsAre("STOP HOVER 50s GO"));
}

TEST_F(ServerTest, AbruptlyDroppedStreamAlsoResumes) {
  FrameMaker maker;
  {
    auto stream = Open("dropped", 3);
    ASSERT_NE(stream, nullptr);
    ASSERT_THAT(SendAll(*stream, maker.Sign({kStop}, 3)), IsEmpty());
    stream->Cancel();
  }
  // The server notices the cancelled stream asynchronously.
  std::unique_ptr<SessionStream> again;
  for (int i = 0; i < 100 && !again; ++i) {
    v1::OpenSession open;
    open.set_session_id("dropped");
    auto s = SessionStream::Open(*stub_, open, absl::Seconds(30));
    if (s.ok())
      again = *std::move(s);
    else
      absl::SleepFor(absl::Milliseconds(20));
  }
  ASSERT_NE(again, nullptr);
  EXPECT_TRUE(again->opened().resumed());
  EXPECT_EQ(again->opened().session().decoder().state(), "SWITCH");
}

TEST_F(ServerTest, SecondStreamIsRefusedUnlessItTakesOver) {
  auto first = Open("taken", 3);
  ASSERT_NE(first, nullptr);
  FrameMaker maker;
  ASSERT_THAT(SendAll(*first, maker.Sign({kStop}, 3)), IsEmpty());

  v1::OpenSession open;
  open.set_session_id("taken");
  auto refused = SessionStream::Open(*stub_, open, absl::Seconds(10));
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_THAT(std::string(refused.status().message()), HasSubstr("take_over"));

  auto second = Open("taken", 3, /*take_over=*/true);
  ASSERT_NE(second, nullptr);
  EXPECT_TRUE(second->opened().resumed());
  EXPECT_THAT(SendAll(*second, maker.Sign({kHover, kGo}, 3)),
              ElementsAre("STOP HOVER GO"));
  // The old stream was cancelled.
  v1::FrameResult r;
  EXPECT_FALSE(first->Write(maker.Next(nullptr)) && first->Read(r));
}

TEST_F(ServerTest, OpenErrorsAreClear) {
  struct Case {
    const char* what;
    v1::OpenSession open;
    absl::StatusCode code;
    const char* message;
  };
  std::vector<Case> cases;
  {
    v1::OpenSession o;
    o.set_session_id("has space");
    cases.push_back(
        {"bad id", o, absl::StatusCode::kInvalidArgument, "session_id"});
  }
  {
    v1::OpenSession o;
    o.mutable_robot()->set_robot_id(std::string(200, 'a'));
    cases.push_back({"robot id too long", o, absl::StatusCode::kInvalidArgument,
                     "open.robot.robot_id: \"aaa"});
  }
  {
    v1::OpenSession o;
    o.mutable_robot()->mutable_camera()->set_camera_id("front\nforged log");
    cases.push_back({"camera id with a newline", o,
                     absl::StatusCode::kInvalidArgument,
                     "open.robot.camera.camera_id: \"front\\nforged log\" "
                     "is not at most 128 bytes without control characters"});
  }
  {
    v1::OpenSession o;
    o.mutable_decoder()->set_grammar_name("klingon");
    cases.push_back(
        {"unknown grammar", o, absl::StatusCode::kNotFound, "klingon"});
  }
  {
    v1::OpenSession o;
    o.mutable_decoder()->set_grammar_text(
        "name: \"x\"\nstart: \"S\"\ntoken { name: \"A\" left: OK right: NOPE "
        "}\n");
    cases.push_back({"bad grammar text", o, absl::StatusCode::kInvalidArgument,
                     "decoder.grammar_text:3:"});
  }
  {
    v1::OpenSession o;
    o.mutable_pipelines()->set_marker_mode(static_cast<v1::MarkerMode>(9));
    cases.push_back({"unknown marker mode", o,
                     absl::StatusCode::kInvalidArgument,
                     "pipelines.marker_mode: unknown value 9"});
  }
  {
    v1::OpenSession o;
    o.mutable_pipelines()->set_gesture_recognizer(
        v1::GESTURE_RECOGNIZER_REGION_CNN);
    o.mutable_pipelines()->mutable_gestures()->add_hand_colours("glove-red");
    cases.push_back({"unknown hand colour", o,
                     absl::StatusCode::kInvalidArgument,
                     "pipelines.gestures.hand_colours: unknown hand colour "
                     "preset \"glove-red\""});
  }
  {
    v1::OpenSession o;
    o.mutable_pipelines()->set_gesture_recognizer(
        v1::GESTURE_RECOGNIZER_REGION_CNN);
    o.mutable_pipelines()->mutable_gestures()->set_min_confidence(1.5f);
    cases.push_back({"confidence out of range", o,
                     absl::StatusCode::kInvalidArgument,
                     "pipelines.gestures.min_confidence"});
  }
  {
    v1::OpenSession o;
    o.mutable_pipelines()->mutable_gestures()->add_hand_colours("glove-blue");
    cases.push_back({"region settings for the default detector", o,
                     absl::StatusCode::kInvalidArgument,
                     "pipelines.gestures: settings of "
                     "GESTURE_RECOGNIZER_REGION_CNN, but the session runs "
                     "GESTURE_RECOGNIZER_DETECTOR_CNN"});
  }
  {
    v1::OpenSession o;
    o.mutable_pipelines()->set_gesture_vote_frames(31);
    cases.push_back({"vote too long", o, absl::StatusCode::kInvalidArgument,
                     "pipelines.gesture_vote_frames: must be 0 (the server's "
                     "default) to 30, not 31"});
  }
  {
    v1::OpenSession o;
    o.mutable_decoder()->set_hold_frames(5000);
    cases.push_back({"hold too long", o, absl::StatusCode::kInvalidArgument,
                     "hold_frames"});
  }
  for (const Case& c : cases) {
    auto s = SessionStream::Open(*stub_, c.open, absl::Seconds(10));
    EXPECT_EQ(s.status().code(), c.code) << c.what << ": " << s.status();
    EXPECT_THAT(std::string(s.status().message()), HasSubstr(c.message))
        << c.what;
  }

  // A stream whose first message is a frame.
  grpc::ClientContext ctx;
  auto raw = stub_->StreamSession(&ctx);
  v1::StreamSessionRequest req;
  req.mutable_frame()->set_sequence(1);
  ASSERT_TRUE(raw->Write(req));
  raw->WritesDone();
  v1::StreamSessionResponse resp;
  EXPECT_FALSE(raw->Read(&resp));
  grpc::Status status = raw->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("must be `open`"));
}

TEST_F(ServerTest, MenuGrammarAndCustomGrammarTextWork) {
  v1::OpenSession open;
  open.set_session_id("menu");
  open.mutable_decoder()->set_grammar_name("menu");
  open.mutable_decoder()->set_hold_frames(2);
  auto stream = SessionStream::Open(*stub_, open, absl::Seconds(30));
  ASSERT_TRUE(stream.ok()) << stream.status();
  FrameMaker maker;
  EXPECT_THAT(
      SendAll(**stream,
              maker.Sign({kGo, Pair(v1::GESTURE_THREE, v1::GESTURE_THREE)}, 2)),
      ElementsAre("MENU 3"));

  v1::OpenSession custom;
  custom.set_session_id("custom");
  custom.mutable_decoder()->set_hold_frames(2);
  custom.mutable_decoder()->set_grammar_text(R"pb(
    name: "lights"
    start: "IDLE"
    token { name: "LIGHTS" left: FIVE right: FIVE }
    token { name: "ON" left: ONE right: ONE }
    state {
      name: "IDLE"
      on { token: "LIGHTS" to: "WHICH" effects: BEGIN_INSTRUCTION }
    }
    state {
      name: "WHICH"
      on { token: "ON" effects: BEGIN_CLAUSE effects: EMIT }
    }
  )pb");
  auto lights = SessionStream::Open(*stub_, custom, absl::Seconds(30));
  ASSERT_TRUE(lights.ok()) << lights.status();
  EXPECT_EQ((*lights)->opened().session().decoder_config().grammar_name(),
            "lights");
  FrameMaker m2;
  EXPECT_THAT(
      SendAll(**lights,
              m2.Sign({kHover, Pair(v1::GESTURE_ONE, v1::GESTURE_ONE)}, 2)),
      ElementsAre("LIGHTS ON"));
}

TEST_F(ServerTest, WatchMirrorsTheSessionsResults) {
  auto stream = Open("watched", 3);
  ASSERT_NE(stream, nullptr);
  Watch watching = StartWatch("watched");
  auto& watch = watching.reader;
  const v1::WatchSessionResponse& first = watching.first;
  ASSERT_TRUE(first.has_session());
  EXPECT_EQ(first.session().watcher_count(), 1u);

  FrameMaker maker;
  const std::vector<v1::Frame> frames = maker.Sign({kStop, kHover, kGo}, 3);
  std::vector<v1::FrameResult> robot_saw;
  for (const v1::Frame& f : frames) {
    auto r = stream->Send(f);
    ASSERT_TRUE(r.ok());
    robot_saw.push_back(*r);
    // Read in step so the small watch queue (4) never overflows here.
    v1::WatchSessionResponse w;
    ASSERT_TRUE(watch->Read(&w));
    EXPECT_EQ(w.dropped_results(), 0u);
    EXPECT_EQ(w.result().SerializeAsString(), r->SerializeAsString());
  }
  EXPECT_EQ(robot_saw.back().instruction().text(), "STOP HOVER GO");

  // Closing the session ends the watch with OK and cancels the robot stream.
  grpc::ClientContext close_ctx;
  v1::CloseSessionRequest close;
  close.set_name("sessions/watched");
  google::protobuf::Empty empty;
  ASSERT_TRUE(stub_->CloseSession(&close_ctx, close, &empty).ok());
  v1::WatchSessionResponse rest;
  while (watch->Read(&rest)) {
  }
  EXPECT_TRUE(watch->Finish().ok());
  v1::Session gone;
  EXPECT_EQ(GetSession("watched", &gone).error_code(),
            grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServerTest, SlowWatcherLosesResultsAndIsToldButNeverSlowsTheRobot) {
  auto stream = Open("slow-watch", 3);
  ASSERT_NE(stream, nullptr);
  // The watcher's own channel with a small, fixed receive window: gRPC's
  // bandwidth probing would otherwise grow it until every result fits and
  // nothing needs dropping.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 16 * 1024);
  auto watch_stub = v1::DiverLink::NewStub(Channel(args));
  Watch watching = StartWatch("slow-watch", watch_stub.get());
  auto& watch = watching.reader;

  // The watcher reads nothing while the robot streams, so its transport
  // window and then its queue of 4 fill up.
  FrameMaker maker;
  const int kFrames = 3000;
  for (int i = 0; i < kFrames; ++i) {
    auto r = stream->Send(maker.Next(i % 2 ? &kStop : nullptr));
    ASSERT_TRUE(r.ok());
    ASSERT_EQ(r->status().code(), 0);
  }
  ASSERT_TRUE(stream->Finish().ok());

  uint64_t received = 0, dropped = 0, last_sequence = 0;
  v1::WatchSessionResponse w;
  while (received + dropped < kFrames && watch->Read(&w)) {
    ++received;
    dropped += w.dropped_results();
    EXPECT_GT(w.result().sequence(), last_sequence);
    last_sequence = w.result().sequence();
  }
  EXPECT_EQ(received + dropped, static_cast<uint64_t>(kFrames));
  EXPECT_GT(dropped, 0u);
  EXPECT_EQ(last_sequence, maker.next_sequence() - 1);
  watching.context->TryCancel();
}

TEST_F(ServerTest, WatchPreviewsAreDownscaledFramesAtTheAskedRate) {
  auto stream = Open("preview-watch", 3);
  ASSERT_NE(stream, nullptr);
  v1::PreviewOptions preview;
  preview.set_max_side(160);
  preview.set_max_fps(2);
  Watch watching = StartWatch("preview-watch", nullptr, &preview);
  auto& watch = watching.reader;

  // Frames 100 ms apart in capture time: a preview is due every fifth. A
  // frame without an image (odd ones) never gets one.
  FrameMaker maker;
  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(30, 120, 200));
  cv::rectangle(frame, cv::Rect(0, 0, 320, 480), cv::Scalar(200, 60, 10),
                cv::FILLED);
  std::vector<uchar> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", frame, jpeg));
  std::vector<uint64_t> previewed;
  for (int i = 0; i < 20; ++i) {
    v1::Frame f = maker.Next(nullptr);
    if (i != 5) {
      f.mutable_image()->set_encoding(v1::Image::JPEG);
      f.mutable_image()->set_data(jpeg.data(), jpeg.size());
    }
    ASSERT_TRUE(stream->Send(f).ok());
    v1::WatchSessionResponse w;
    ASSERT_TRUE(watch->Read(&w));
    EXPECT_EQ(w.result().sequence(), f.sequence());
    if (w.preview_jpeg().empty()) continue;
    previewed.push_back(f.sequence());
    const std::vector<uchar> bytes(w.preview_jpeg().begin(),
                                   w.preview_jpeg().end());
    const cv::Mat small = cv::imdecode(bytes, cv::IMREAD_COLOR);
    ASSERT_FALSE(small.empty()) << "preview of frame " << f.sequence();
    EXPECT_EQ(small.cols, 160);
    EXPECT_EQ(small.rows, 120);
    // The same picture, smaller: the left half blue, the right half orange.
    const cv::Scalar left = cv::mean(small(cv::Rect(10, 10, 60, 100)));
    const cv::Scalar right = cv::mean(small(cv::Rect(90, 10, 60, 100)));
    EXPECT_NEAR(left[0], 200, 12);
    EXPECT_NEAR(right[2], 200, 12);
  }
  // Frame 1 starts the interval; 6 has no image, so 7 is the next one due.
  EXPECT_EQ(previewed, (std::vector<uint64_t>{1, 7, 12, 17}));
  watching.context->TryCancel();
}

TEST_F(ServerTest, PreviewOptionsBeyondTheServersLimitsAreRefused) {
  auto stream = Open("preview-limits", 3);
  ASSERT_NE(stream, nullptr);
  struct Case {
    uint32_t max_side;
    float max_fps;
    uint32_t quality;
    std::string message;
  };
  for (const Case& c :
       {Case{5000, 1, 0, "max_preview_side"}, Case{0, 50, 0, "max_preview_fps"},
        Case{0, -1, 0, "preview.max_fps"},
        Case{0, std::nanf(""), 0, "preview.max_fps"},
        Case{0, 0, 101, "preview.jpeg_quality"}}) {
    grpc::ClientContext context;
    v1::WatchSessionRequest request;
    request.set_name("sessions/preview-limits");
    request.mutable_preview()->set_max_side(c.max_side);
    request.mutable_preview()->set_max_fps(c.max_fps);
    request.mutable_preview()->set_jpeg_quality(c.quality);
    auto reader = stub_->WatchSession(&context, request);
    v1::WatchSessionResponse first;
    EXPECT_FALSE(reader->Read(&first));
    const grpc::Status status = reader->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << c.message;
    EXPECT_THAT(status.error_message(), HasSubstr(c.message));
  }
  // Nothing was registered: the session has no watcher and streams on.
  v1::Session session;
  ASSERT_TRUE(GetSession("preview-limits", &session).ok());
  EXPECT_EQ(session.watcher_count(), 0u);
  FrameMaker maker;
  auto r = stream->Send(maker.Next(&kStop));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status().code(), 0);
}

// A robot that sends without waiting for results, faster than the server
// runs its detectors: stale frames are dropped, every drop is counted in
// the next result, the results stay in order and the newest frame is
// always answered.
TEST_F(ServerTest, AFloodOfFramesIsThinnedLatestFrameWinsAndEveryDropIsTold) {
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(60)));
  auto stream = stub_->StreamSession(&context);
  v1::StreamSessionRequest request;
  request.mutable_open()->set_session_id("flood");
  ASSERT_TRUE(stream->Write(request));
  v1::StreamSessionResponse response;
  ASSERT_TRUE(stream->Read(&response));
  ASSERT_TRUE(response.has_opened());

  cv::Mat image(240, 320, CV_8UC3);
  for (int y = 0; y < image.rows; ++y)
    image.row(y).setTo(cv::Scalar(y, 100, 255 - y));
  std::vector<uchar> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", image, jpeg));
  constexpr int kFrames = 300;
  std::thread sender([&] {
    FrameMaker maker;
    for (int i = 0; i < kFrames; ++i) {
      v1::StreamSessionRequest r;
      *r.mutable_frame() = maker.Next(nullptr);
      r.mutable_frame()->mutable_image()->set_encoding(v1::Image::JPEG);
      r.mutable_frame()->mutable_image()->set_data(jpeg.data(), jpeg.size());
      if (!stream->Write(r)) break;
    }
    stream->WritesDone();
  });
  uint64_t results = 0, dropped = 0, last_sequence = 0;
  while (stream->Read(&response)) {
    ASSERT_TRUE(response.has_result());
    const v1::FrameResult& r = response.result();
    EXPECT_EQ(r.status().code(), 0) << r.status().message();
    EXPECT_GT(r.sequence(), last_sequence);
    // What was dropped is exactly the gap since the previous result.
    EXPECT_EQ(r.dropped_frames(), r.sequence() - last_sequence - 1);
    last_sequence = r.sequence();
    ++results;
    dropped += r.dropped_frames();
  }
  sender.join();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_EQ(results + dropped, static_cast<uint64_t>(kFrames));
  EXPECT_GT(dropped, 0u) << "the detectors kept up with a flood";
  EXPECT_EQ(last_sequence, static_cast<uint64_t>(kFrames));
  v1::Session session;
  ASSERT_TRUE(GetSession("flood", &session).ok());
  EXPECT_EQ(session.stats().frames_received(), static_cast<uint64_t>(kFrames));
  EXPECT_EQ(session.stats().frames_dropped(), dropped);
}

// A stream's deadline ends it on the server as on the client; the session
// then waits for a resume like any dropped robot's, its decoder kept.
TEST_F(ServerTest, AStreamsDeadlineEndsItAndTheSessionWaitsForAResume) {
  grpc::ClientContext context;
  context.set_deadline(
      absl::ToChronoTime(absl::Now() + absl::Seconds(1) * testing::kSlowdown));
  auto stream = stub_->StreamSession(&context);
  v1::StreamSessionRequest request;
  request.mutable_open()->set_session_id("deadline");
  request.mutable_open()->mutable_decoder()->set_hold_frames(2);
  ASSERT_TRUE(stream->Write(request));
  v1::StreamSessionResponse response;
  ASSERT_TRUE(stream->Read(&response));
  FrameMaker maker;
  for (int i = 0; i < 3; ++i) {
    *request.mutable_frame() = maker.Next(&kStop);
    ASSERT_TRUE(stream->Write(request));
    ASSERT_TRUE(stream->Read(&response));
  }
  // Nothing more is sent; the deadline passes.
  EXPECT_FALSE(stream->Read(&response));
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  v1::Session session;
  for (int i = 0; i < 100; ++i) {
    ASSERT_TRUE(GetSession("deadline", &session).ok());
    if (session.state() == v1::Session::DETACHED) break;
    absl::SleepFor(absl::Milliseconds(20));
  }
  EXPECT_EQ(session.state(), v1::Session::DETACHED);
  EXPECT_EQ(session.decoder().accepted_tokens_size(), 1);  // STOP, kept.
  auto resumed = Open("deadline", 2);
  ASSERT_NE(resumed, nullptr);
  EXPECT_TRUE(resumed->opened().resumed());
}

TEST_F(ServerTest, ConsoleRpcsListGetUpdateResetAndClose) {
  auto stream = Open("console", 5);
  ASSERT_NE(stream, nullptr);
  FrameMaker maker;
  ASSERT_THAT(SendAll(*stream, maker.Sign({kStop}, 5)), IsEmpty());

  {
    grpc::ClientContext ctx;
    v1::ListSessionsRequest req;
    v1::ListSessionsResponse resp;
    ASSERT_TRUE(stub_->ListSessions(&ctx, req, &resp).ok());
    bool found = false;
    for (const v1::Session& s : resp.sessions()) {
      if (s.session_id() == "console") {
        found = true;
        EXPECT_EQ(s.state(), v1::Session::ATTACHED);
        EXPECT_EQ(s.robot().robot_id(), "aqua-test");
        EXPECT_EQ(s.decoder().state(), "SWITCH");
      }
    }
    EXPECT_TRUE(found);
  }
  {
    grpc::ClientContext ctx;
    v1::UpdateSessionRequest req;
    req.mutable_session()->set_name("sessions/console");
    req.mutable_session()->mutable_decoder_config()->set_hold_frames(2);
    req.mutable_update_mask()->add_paths("decoder_config.hold_frames");
    v1::Session resp;
    ASSERT_TRUE(stub_->UpdateSession(&ctx, req, &resp).ok());
    EXPECT_EQ(resp.decoder_config().hold_frames(), 2u);
  }
  {
    grpc::ClientContext ctx;
    v1::UpdateSessionRequest req;
    req.mutable_session()->set_name("sessions/console");
    req.mutable_update_mask()->add_paths("robot");
    v1::Session resp;
    grpc::Status s = stub_->UpdateSession(&ctx, req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("\"robot\" cannot be updated"));
  }
  // HOVER now needs 2 frames.
  EXPECT_THAT(SendAll(*stream, maker.Sign({kHover}, 2)), IsEmpty());
  {
    grpc::ClientContext ctx;
    v1::ResetSessionRequest req;
    req.set_name("sessions/console");
    v1::Session resp;
    ASSERT_TRUE(stub_->ResetSession(&ctx, req, &resp).ok());
    EXPECT_EQ(resp.decoder().state(), "IDLE");
    EXPECT_EQ(resp.decoder().accepted_tokens_size(), 0);
  }
  auto after_reset = stream->Send(maker.Next(nullptr));
  ASSERT_TRUE(after_reset.ok());
  ASSERT_EQ(after_reset->events_size(), 1);
  EXPECT_EQ(after_reset->events(0).kind(), v1::DecoderEvent::DECODER_RESET);
  EXPECT_EQ(after_reset->events(0).partial_text(), "STOP HOVER");
  // GO alone after the reset decodes nothing.
  EXPECT_THAT(SendAll(*stream, maker.Sign({kGo}, 2)), IsEmpty());

  v1::Session s;
  EXPECT_EQ(GetSession("nope", &s).error_code(), grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext ctx;
  v1::GetSessionRequest bad_name;
  bad_name.set_name("console");
  EXPECT_EQ(stub_->GetSession(&ctx, bad_name, &s).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(ServerTest, AnalyzeImageDecodesOneImage) {
  grpc::ClientContext ctx;
  v1::AnalyzeImageRequest req;
  req.mutable_image()->set_encoding(v1::Image::PNG);
  req.mutable_image()->set_data(Png(64, 48));
  v1::AnalyzeImageResponse resp;
  ASSERT_TRUE(stub_->AnalyzeImage(&ctx, req, &resp).ok());
  EXPECT_EQ(resp.width(), 64u);
  EXPECT_EQ(resp.height(), 48u);

  grpc::ClientContext bad_ctx;
  req.mutable_image()->set_data("garbage");
  grpc::Status s = stub_->AnalyzeImage(&bad_ctx, req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  grpc::ClientContext mdpm_ctx;
  req.mutable_image()->set_data(Png(64, 48));
  req.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_MDPM);
  s = stub_->AnalyzeImage(&mdpm_ctx, req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("sequence"));
}

// A diver swimming away from the camera in the pool, 3 m ahead, at 10 fps.
sim::Scenario PoolSwimmer(int frames) {
  sim::Scenario scenario;
  scenario.set_preset("pool");
  scenario.set_seed(2);
  scenario.set_frames(frames);
  scenario.set_fps(10);
  scenario.mutable_camera()->mutable_position()->set_z(-1.6f);
  sim::Swimmer* swimmer = scenario.add_swimmer();
  swimmer->mutable_start()->set_y(3.0f);
  swimmer->mutable_start()->set_z(-1.5f);
  swimmer->set_kick_hz(1.5f);
  swimmer->set_speed_mps(0.2f);
  swimmer->set_fins("yellow");
  return scenario;
}

std::string Jpeg(const cv::Mat& image) {
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", image, jpeg, {cv::IMWRITE_JPEG_QUALITY, 90});
  return std::string(jpeg.begin(), jpeg.end());
}

// Frame `f` of a 10 fps stream carrying `image` as JPEG.
v1::Frame JpegFrame(const cv::Mat& image, int f) {
  v1::Frame frame;
  frame.set_sequence(static_cast<uint64_t>(f) + 1);
  *frame.mutable_capture_time() =
      google::protobuf::util::TimeUtil::MillisecondsToTimestamp(
          1'800'000'000'000 + f * 100);
  frame.mutable_image()->set_encoding(v1::Image::JPEG);
  frame.mutable_image()->set_data(Jpeg(image));
  return frame;
}

cv::Rect2f ToRect(const v1::BoundingBox& b) {
  return cv::Rect2f(b.x_min(), b.y_min(), b.x_max() - b.x_min(),
                    b.y_max() - b.y_min());
}

float Iou(const cv::Rect2f& a, const cv::Rect2f& b) {
  const float inter = (a & b).area();
  return inter / (a.area() + b.area() - inter);
}

// A diver facing the camera 2.5 m away in the pool, signing, at 10 fps.
sim::Scenario PoolSigner(int frames) {
  sim::Scenario scenario;
  scenario.set_preset("pool");
  scenario.set_seed(3);
  scenario.set_frames(frames);
  scenario.set_fps(10);
  scenario.mutable_camera()->mutable_position()->set_z(-1.5f);
  sim::Signer* signer = scenario.add_signer();
  signer->set_distance_m(2.5f);
  signer->set_instruction("STOP HOVER 5 GO");
  return scenario;
}

TEST_F(ServerTest, DefaultSessionDetectsAndTracksASyntheticDiver) {
  auto simulation = sim::Simulation::Create(PoolSigner(30));
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  v1::OpenSession open;
  open.set_session_id("cnn-signer");
  auto stream = SessionStream::Open(*stub_, open, absl::Seconds(60));
  ASSERT_TRUE(stream.ok()) << stream.status();
  // The server's default detector is the CNN with the box tracker.
  EXPECT_EQ((*stream)->opened().session().pipelines().diver_detector(),
            v1::DIVER_DETECTOR_CNN);
  int tracked = 0, on_the_diver = 0;
  std::set<uint32_t> track_ids;
  for (int f = 0; f < simulation->frames(); ++f) {
    sim::FrameTruth truth;
    const cv::Mat image = renderer.Render(simulation->At(f), f, &truth);
    auto r = (*stream)->Send(JpegFrame(image, f));
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status().code(), 0) << r->status().message();
    for (const v1::DiverDetection& d : r->divers()) {
      if (d.object_class() != v1::DiverDetection::DIVER) continue;
      ++tracked;
      track_ids.insert(d.track_id());
      EXPECT_NE(d.track_id(), 0u) << "streams report tracked boxes";
      EXPECT_TRUE(d.source() == v1::DETECTION_SOURCE_CNN ||
                  d.source() == v1::DETECTION_SOURCE_TRACKER);
      const cv::Rect2f label(truth.divers[0].box);
      if (Iou(ToRect(d.box()), label) >= 0.5f) ++on_the_diver;
    }
  }
  // The tracker confirms a track on its third consecutive detection.
  EXPECT_GE(tracked, 20) << "of 30 frames";
  EXPECT_GE(on_the_diver, tracked * 8 / 10);
  EXPECT_EQ(track_ids.size(), 1u) << "one diver, one track";
}

// How many of the first `frames` frames of PoolSigner come back with a
// tracked diver, streamed through a default session of `stub`'s server.
int FramesWithATrackedDiver(v1::DiverLink::Stub& stub, int frames) {
  auto simulation = sim::Simulation::Create(PoolSigner(frames));
  EXPECT_TRUE(simulation.ok()) << simulation.status();
  if (!simulation.ok()) return -1;
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  v1::OpenSession open;
  open.set_session_id("tracked-diver");
  auto stream = SessionStream::Open(stub, open, absl::Seconds(60));
  EXPECT_TRUE(stream.ok()) << stream.status();
  if (!stream.ok()) return -1;
  int tracked = 0;
  for (int f = 0; f < frames; ++f) {
    auto r = (*stream)->Send(
        JpegFrame(renderer.Render(simulation->At(f), f, nullptr), f));
    EXPECT_TRUE(r.ok()) << r.status();
    if (!r.ok()) return -1;
    for (const v1::DiverDetection& d : r->divers()) {
      if (d.object_class() == v1::DiverDetection::DIVER) {
        ++tracked;
        break;
      }
    }
  }
  return tracked;
}

// The server's box_tracker setting reaches its sessions' trackers: a track
// that needs more detections than the stream has frames is never
// confirmed, where the default (3) confirms one on the third frame.
TEST_F(ServerTest, TheBoxTrackerSettingReachesEverySession) {
  constexpr int kFrames = 8;
  EXPECT_GE(FramesWithATrackedDiver(*stub_, kFrames), kFrames - 3)
      << "the default server";

  const std::string config = testing::MakeTempDir() + "/diverlinkd.textproto";
  WriteFile(config,
            absl::StrCat("box_tracker { min_hits: ", kFrames + 1, " }\n"));
  auto server = testing::ServerProcess::Start({"--config=" + config});
  ASSERT_TRUE(server.ok()) << server.status();
  auto stub = v1::DiverLink::NewStub(grpc::CreateChannel(
      (*server)->address(), grpc::InsecureChannelCredentials()));
  EXPECT_EQ(FramesWithATrackedDiver(*stub, kFrames), 0)
      << "min_hits " << kFrames + 1;
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// A diver 2 m away in the pool signing gestures.md's first instruction,
// streamed as JPEG through the default session: the gesture detector
// reports the hands on the diver's hands with their sides, and the decoder
// sees
// exactly the token those hands make. (Whether the six instructions come
// out exactly is an accuracy figure, measured by diverlink-eval gestures:
// docs/gestures.md.)
TEST_F(ServerTest, DefaultSessionReportsTheSignersHandsAndDecodesTheirToken) {
  sim::Scenario scenario;
  scenario.set_preset("pool");
  scenario.set_seed(11);
  scenario.set_fps(10);
  scenario.mutable_camera()->mutable_position()->set_z(-1.5f);
  sim::Signer* signer = scenario.add_signer();
  signer->set_distance_m(2.0f);
  signer->set_instruction("STOP HOVER 5 GO");
  signer->set_hold_frames(14);
  signer->set_transition_frames(4);
  signer->set_lead_in_frames(5);
  scenario.set_frames(5 + 4 * 18 + 5);
  auto simulation = sim::Simulation::Create(scenario);
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());

  v1::OpenSession open;
  open.set_session_id("signer-hands");
  auto stream = SessionStream::Open(*stub_, open, absl::Seconds(120));
  ASSERT_TRUE(stream.ok()) << stream.status();
  EXPECT_EQ((*stream)->opened().session().pipelines().gesture_recognizer(),
            v1::GESTURE_RECOGNIZER_DETECTOR_CNN);
  EXPECT_EQ((*stream)->opened().session().pipelines().gesture_vote_frames(),
            static_cast<uint32_t>(perception::kDefaultVoteFramesDetectorCnn));
  int labelled_hands = 0, found_on_them = 0, accepted = 0;
  for (int f = 0; f < simulation->frames(); ++f) {
    sim::FrameTruth truth;
    const cv::Mat image = renderer.Render(simulation->At(f), f, &truth);
    auto r = (*stream)->Send(JpegFrame(image, f));
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status().code(), 0) << r->status().message();
    EXPECT_GT(r->timings().gesture_recognition().nanos(), 0);
    const v1::HandDetection* left = nullptr;
    const v1::HandDetection* right = nullptr;
    for (const v1::HandDetection& h : r->hands()) {
      EXPECT_EQ(h.source(), v1::DETECTION_SOURCE_DETECTOR_CNN);
      EXPECT_NE(h.gesture(), v1::GESTURE_UNSPECIFIED);
      (h.side() == v1::HAND_SIDE_LEFT ? left : right) = &h;
    }
    // The decoder saw exactly the pair the hands make, or nothing.
    ASSERT_EQ(r->has_observed_token(), left != nullptr && right != nullptr);
    if (r->has_observed_token()) {
      EXPECT_EQ(r->observed_token().left(), left->gesture());
      EXPECT_EQ(r->observed_token().right(), right->gesture());
    }
    for (const v1::DecoderEvent& e : r->events()) {
      accepted += e.kind() == v1::DecoderEvent::TOKEN_ACCEPTED;
    }
    for (const sim::HandTruth& hand : truth.hands) {
      if (hand.visible_pixels < 100) continue;
      ++labelled_hands;
      const v1::HandDetection* found = hand.right_hand ? right : left;
      if (found != nullptr &&
          Iou(ToRect(found->box()), cv::Rect2f(hand.box)) >= 0.3f) {
        ++found_on_them;
      }
    }
  }
  ASSERT_GT(labelled_hands, 100);
  EXPECT_GE(found_on_them, labelled_hands / 2)
      << "hands reported on the diver's hand of that side";
  EXPECT_GE(accepted, 1) << "the recognised tokens reach the decoder";
}

// Pipeline A, the paper's region selection and gesture CNN: a session
// asking for it opens and reads a signer's hands, reported as its own.
TEST_F(ServerTest, RegionPipelineReadsASignersHands) {
  auto simulation = sim::Simulation::Create(PoolSigner(20));
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  v1::OpenSession open;
  open.set_session_id("pipeline-a");
  open.mutable_pipelines()->set_gesture_recognizer(
      v1::GESTURE_RECOGNIZER_REGION_CNN);
  auto stream = SessionStream::Open(*stub_, open, absl::Seconds(60));
  ASSERT_TRUE(stream.ok()) << stream.status();
  int hands = 0;
  for (int f = 0; f < simulation->frames(); ++f) {
    auto r = (*stream)->Send(
        JpegFrame(renderer.Render(simulation->At(f), f, nullptr), f));
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status().code(), 0) << r->status().message();
    for (const v1::HandDetection& h : r->hands()) {
      EXPECT_EQ(h.source(), v1::DETECTION_SOURCE_REGION_CNN);
      ++hands;
    }
  }
  EXPECT_GT(hands, 0) << "no hand in " << simulation->frames() << " frames";
}

// Each call answers for its own image with the detector's boxes as found
// (untracked). A swimmer seen from behind is not found in every frame by the
// shipped model (docs/detectors.md), so ten frames are sent: the diver must be
// found in some, and every diver box reported must be on it. (Robot boxes are
// left out: the model sometimes reads a yellow fin as a robot.)
TEST_F(ServerTest, AnalyzeImageFindsTheDiverInOneFrame) {
  auto simulation = sim::Simulation::Create(PoolSwimmer(10));
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  int found = 0;
  for (int f = 0; f < simulation->frames(); ++f) {
    sim::FrameTruth truth;
    const cv::Mat image = renderer.Render(simulation->At(f), f, &truth);
    grpc::ClientContext ctx;
    v1::AnalyzeImageRequest req;
    req.mutable_image()->set_encoding(v1::Image::JPEG);
    req.mutable_image()->set_data(Jpeg(image));
    v1::AnalyzeImageResponse resp;
    ASSERT_TRUE(stub_->AnalyzeImage(&ctx, req, &resp).ok());
    bool diver = false;
    for (const v1::DiverDetection& d : resp.divers()) {
      EXPECT_EQ(d.source(), v1::DETECTION_SOURCE_CNN);
      EXPECT_EQ(d.track_id(), 0u) << "one image is not tracked";
      if (d.object_class() != v1::DiverDetection::DIVER) continue;
      EXPECT_GE(Iou(ToRect(d.box()), cv::Rect2f(truth.divers[0].box)), 0.5f)
          << "frame " << f;
      diver = true;
    }
    if (diver) ++found;
    EXPECT_GT(resp.timings().diver_detection().nanos(), 0);
    // The default gesture pipeline ran too (a swimmer shows no hands).
    EXPECT_GT(resp.timings().gesture_recognition().nanos(), 0);
  }
  EXPECT_GT(found, 0) << "the diver was found in none of "
                      << simulation->frames() << " frames";
}

// One-image analysis keeps its pipelines for the next call: a reused
// pipeline answers as a fresh one (nothing of the previous image is kept,
// such as the hands the region selector saw last), and a call asking for
// other pipelines gets those.
TEST_F(ServerTest, AnalyzeImageAnswersAlikeWithReusedPipelines) {
  auto simulation = sim::Simulation::Create(PoolSigner(30));
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  const std::string first =
      Jpeg(renderer.Render(simulation->At(5), 5, nullptr));
  const std::string other =
      Jpeg(renderer.Render(simulation->At(25), 25, nullptr));
  auto analyze = [&](const std::string& jpeg, v1::GestureRecognizer gestures,
                     v1::AnalyzeImageResponse& resp) {
    grpc::ClientContext ctx;
    v1::AnalyzeImageRequest req;
    req.mutable_image()->set_encoding(v1::Image::JPEG);
    req.mutable_image()->set_data(jpeg);
    req.mutable_pipelines()->set_gesture_recognizer(gestures);
    return stub_->AnalyzeImage(&ctx, req, &resp);
  };
  v1::AnalyzeImageResponse fresh, between, reused, no_gestures;
  ASSERT_TRUE(analyze(first, v1::GESTURE_RECOGNIZER_UNSPECIFIED, fresh).ok());
  ASSERT_TRUE(analyze(other, v1::GESTURE_RECOGNIZER_UNSPECIFIED, between).ok());
  ASSERT_TRUE(analyze(first, v1::GESTURE_RECOGNIZER_UNSPECIFIED, reused).ok());
  ASSERT_GE(fresh.divers_size(), 1);
  ASSERT_GE(fresh.hands_size(), 1) << "the signer's hands are read";
  fresh.clear_timings();
  reused.clear_timings();
  EXPECT_EQ(reused.SerializeAsString(), fresh.SerializeAsString())
      << "fresh:\n"
      << fresh.DebugString() << "reused:\n"
      << reused.DebugString();

  ASSERT_TRUE(analyze(first, v1::GESTURE_RECOGNIZER_NONE, no_gestures).ok());
  EXPECT_EQ(no_gestures.hands_size(), 0);
  EXPECT_EQ(no_gestures.timings().gesture_recognition().nanos(), 0);
  ASSERT_EQ(no_gestures.divers_size(), fresh.divers_size());
  EXPECT_EQ(no_gestures.divers(0).SerializeAsString(),
            fresh.divers(0).SerializeAsString());
}

TEST_F(ServerTest, MdpmSessionGetsDiverBoxesOfASyntheticSwimmer) {
  auto simulation = sim::Simulation::Create(PoolSwimmer(45));
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());

  v1::OpenSession open;
  open.set_session_id("mdpm-swimmer");
  open.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_MDPM);
  open.mutable_pipelines()->mutable_mdpm()->set_flipper_colour("yellow");
  auto stream = SessionStream::Open(*stub_, open, absl::Seconds(60));
  ASSERT_TRUE(stream.ok()) << stream.status();
  EXPECT_EQ((*stream)->opened().session().pipelines().diver_detector(),
            v1::DIVER_DETECTOR_MDPM);
  int detections = 0, on_the_diver = 0;
  for (int f = 0; f < simulation->frames(); ++f) {
    sim::FrameTruth truth;
    const cv::Mat image = renderer.Render(simulation->At(f), f, &truth);
    auto r = (*stream)->Send(JpegFrame(image, f));
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status().code(), 0) << r->status().message();
    if (f < 14) {
      EXPECT_EQ(r->divers_size(), 0) << "before T frames";
    }
    for (const v1::DiverDetection& d : r->divers()) {
      ++detections;
      EXPECT_EQ(d.source(), v1::DETECTION_SOURCE_MDPM);
      EXPECT_EQ(d.object_class(), v1::DiverDetection::DIVER);
      EXPECT_GT(d.confidence(), 0.5f);
      EXPECT_NEAR(d.normalized_box().x_max(), d.box().x_max() / 640.0f, 1e-4);
      const cv::Rect box(static_cast<int>(d.box().x_min()),
                         static_cast<int>(d.box().y_min()),
                         static_cast<int>(d.box().x_max() - d.box().x_min()),
                         static_cast<int>(d.box().y_max() - d.box().y_min()));
      if ((box & truth.divers[0].box).area() > 0) ++on_the_diver;
    }
  }
  EXPECT_GE(detections, 10) << "of 31 frames after the slide filled";
  EXPECT_EQ(on_the_diver, detections);
}

// Found by fuzz_request: a frame lower than one MDPM window read past its
// last row, and OpenCV's exception took the whole server down. Such a frame
// now gets its result with no diver, and the session goes on.
TEST_F(ServerTest, AnMdpmFrameSmallerThanAWindowFindsNothingAndCrashesNothing) {
  v1::OpenSession open;
  open.set_session_id("mdpm-tiny");
  open.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_MDPM);
  open.mutable_pipelines()->set_gesture_recognizer(v1::GESTURE_RECOGNIZER_NONE);
  auto stream = SessionStream::Open(*stub_, open, absl::Seconds(30));
  ASSERT_TRUE(stream.ok()) << stream.status();
  FrameMaker maker;
  for (const cv::Size size :
       {cv::Size(200, 2), cv::Size(3, 300), cv::Size(160, 120)}) {
    v1::Frame f = maker.Next(nullptr);
    f.mutable_image()->set_encoding(v1::Image::BGR8);
    f.mutable_image()->set_width(static_cast<uint32_t>(size.width));
    f.mutable_image()->set_height(static_cast<uint32_t>(size.height));
    f.mutable_image()->set_data(std::string(size.area() * 3, '\x50'));
    auto r = (*stream)->Send(f);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->status().code(), 0) << r->status().message();
    EXPECT_EQ(r->divers_size(), 0);
  }
  EXPECT_TRUE((*stream)->Finish().ok());
}

TEST_F(ServerTest, BadMdpmOptionsAreRefusedAtOpen) {
  v1::OpenSession open;
  open.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_MDPM);
  open.mutable_pipelines()->mutable_mdpm()->set_flipper_colour("pink");
  auto s = SessionStream::Open(*stub_, open, absl::Seconds(10));
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("pink"));
  open.mutable_pipelines()->mutable_mdpm()->set_flipper_colour("");
  open.mutable_pipelines()->mutable_mdpm()->set_slide_frames(2);
  s = SessionStream::Open(*stub_, open, absl::Seconds(10));
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("slide_frames"));
  // Valid settings under another detector would be silently unused.
  open.mutable_pipelines()->mutable_mdpm()->set_slide_frames(15);
  open.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_CNN);
  s = SessionStream::Open(*stub_, open, absl::Seconds(10));
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.status().message()),
              HasSubstr("pipelines.mdpm: settings of DIVER_DETECTOR_MDPM, but "
                        "the session runs DIVER_DETECTOR_CNN"));
}

TEST_F(ServerTest, HealthAndReflectionAnswer) {
  auto health = grpc::health::v1::Health::NewStub(channel_);
  for (const std::string service : {"", "diverlink.v1.DiverLink"}) {
    grpc::ClientContext ctx;
    grpc::health::v1::HealthCheckRequest req;
    req.set_service(service);
    grpc::health::v1::HealthCheckResponse resp;
    ASSERT_TRUE(health->Check(&ctx, req, &resp).ok()) << service;
    EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING)
        << service;
  }

  // What `grpcurl -plaintext HOST:PORT list` asks.
  auto reflection =
      grpc::reflection::v1alpha::ServerReflection::NewStub(channel_);
  grpc::ClientContext ctx;
  auto call = reflection->ServerReflectionInfo(&ctx);
  grpc::reflection::v1alpha::ServerReflectionRequest req;
  req.set_list_services("");
  ASSERT_TRUE(call->Write(req));
  grpc::reflection::v1alpha::ServerReflectionResponse resp;
  ASSERT_TRUE(call->Read(&resp));
  std::vector<std::string> services;
  for (const auto& s : resp.list_services_response().service())
    services.push_back(s.name());
  EXPECT_THAT(services, ::testing::IsSupersetOf({"diverlink.v1.DiverLink",
                                                 "grpc.health.v1.Health"}));

  // And what `grpcurl describe` needs: the API's file descriptor.
  req.set_file_containing_symbol("diverlink.v1.DiverLink");
  ASSERT_TRUE(call->Write(req));
  ASSERT_TRUE(call->Read(&resp));
  EXPECT_GT(resp.file_descriptor_response().file_descriptor_proto_size(), 0);
  call->WritesDone();
  EXPECT_TRUE(call->Finish().ok());
}

// Servers with their own settings.

TEST(ServerLimitsTest, SessionCapGivesResourceExhaustedAtOpen) {
  // The two streams are still open at Stop: a short grace period ends them.
  auto server = testing::ServerProcess::Start(
      {"--max_sessions=2", "--shutdown_grace=300ms"});
  ASSERT_TRUE(server.ok()) << server.status();
  auto channel = grpc::CreateChannel((*server)->address(),
                                     grpc::InsecureChannelCredentials());
  auto stub = v1::DiverLink::NewStub(channel);
  std::vector<std::unique_ptr<SessionStream>> open_streams;
  for (const char* id : {"a", "b"}) {
    v1::OpenSession open;
    open.set_session_id(id);
    auto s = SessionStream::Open(*stub, open, absl::Seconds(30));
    ASSERT_TRUE(s.ok()) << s.status();
    open_streams.push_back(*std::move(s));
  }
  v1::OpenSession third;
  third.set_session_id("c");
  auto refused = SessionStream::Open(*stub, third, absl::Seconds(10));
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(refused.status().message()),
              HasSubstr("max_sessions 2"));
  // The sessions already open are unharmed.
  FrameMaker maker;
  auto r = open_streams[0]->Send(maker.Next(&kStop));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status().code(), 0);
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

TEST(ServerLimitsTest, DetachedSessionExpiresAfterItsTtlAndIsFreed) {
  auto server =
      testing::ServerProcess::Start({"--session_ttl=300ms", "--hold_frames=2"});
  ASSERT_TRUE(server.ok()) << server.status();
  auto channel = grpc::CreateChannel((*server)->address(),
                                     grpc::InsecureChannelCredentials());
  auto stub = v1::DiverLink::NewStub(channel);
  v1::OpenSession open;
  open.set_session_id("short-lived");
  {
    auto s = SessionStream::Open(*stub, open, absl::Seconds(30));
    ASSERT_TRUE(s.ok());
    FrameMaker maker;
    for (const v1::Frame& f : maker.Sign({kStop}, 2))
      ASSERT_TRUE((*s)->Send(f).ok());
    ASSERT_TRUE((*s)->Finish().ok());
  }
  absl::SleepFor(absl::Seconds(1.5));
  grpc::ClientContext ctx;
  v1::GetSessionRequest req;
  req.set_name("sessions/short-lived");
  v1::Session session;
  EXPECT_EQ(stub->GetSession(&ctx, req, &session).error_code(),
            grpc::StatusCode::NOT_FOUND);
  auto again = SessionStream::Open(*stub, open, absl::Seconds(30));
  ASSERT_TRUE(again.ok());
  EXPECT_FALSE((*again)->opened().resumed());
  EXPECT_EQ((*again)->opened().session().decoder().accepted_tokens_size(), 0);
  again->reset();
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
  EXPECT_THAT((*server)->Log(), HasSubstr("freed 1 expired session"));
}

TEST(ServerLimitsTest, UnixSocketServesLikeTcp) {
  const std::string socket = testing::MakeTempDir() + "/diverlink.sock";
  auto server = testing::ServerProcess::Start(
      {"--listen=127.0.0.1:0,unix:" + socket, "--hold_frames=2"});
  ASSERT_TRUE(server.ok()) << server.status();
  auto channel =
      grpc::CreateChannel("unix:" + socket, grpc::InsecureChannelCredentials());
  auto stub = v1::DiverLink::NewStub(channel);
  v1::OpenSession open;
  auto s = SessionStream::Open(*stub, open, absl::Seconds(30));
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_FALSE((*s)->opened().session().session_id().empty());
  FrameMaker maker;
  std::vector<std::string> texts;
  for (const v1::Frame& f : maker.Sign({kStop, kHover, kGo}, 2)) {
    auto r = (*s)->Send(f);
    ASSERT_TRUE(r.ok());
    if (r->has_instruction()) texts.push_back(r->instruction().text());
  }
  EXPECT_THAT(texts, ElementsAre("STOP HOVER GO"));
  s->reset();
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// The shutdown tests' own diverlinkd (10 s of grace) with one stream open
// on session `session_id`. Members end in reverse: the stream first.
struct ServerWithStream {
  std::unique_ptr<testing::ServerProcess> server;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::DiverLink::Stub> stub;
  std::unique_ptr<SessionStream> stream;
};

absl::StatusOr<ServerWithStream> StartServerWithStream(
    const std::string& session_id) {
  ServerWithStream out;
  auto server = testing::ServerProcess::Start({"--shutdown_grace=10s"});
  if (!server.ok()) return server.status();
  out.server = *std::move(server);
  out.channel = grpc::CreateChannel(out.server->address(),
                                    grpc::InsecureChannelCredentials());
  out.stub = v1::DiverLink::NewStub(out.channel);
  v1::OpenSession open;
  open.set_session_id(session_id);
  auto stream = SessionStream::Open(*out.stub, open, absl::Seconds(30));
  if (!stream.ok()) return stream.status();
  out.stream = *std::move(stream);
  return out;
}

TEST(ServerLimitsTest, SigtermEndsStreamsWithUnavailableAndExitsCleanly) {
  auto started = StartServerWithStream("draining");
  ASSERT_TRUE(started.ok()) << started.status();
  testing::ServerProcess* server = started->server.get();
  SessionStream* s = started->stream.get();
  FrameMaker maker;
  ASSERT_TRUE(s->Send(maker.Next(&kStop)).ok());

  server->Terminate();
  // The robot keeps streaming; the frame in flight is answered, then the
  // stream ends with UNAVAILABLE well before the grace period is over.
  // (Sends for up to 8 s: on a loaded machine SIGTERM may take a while to
  // reach the server's signal thread.)
  absl::Status ended;
  for (int i = 0; i < 400; ++i) {
    auto r = s->Send(maker.Next(&kStop));
    if (!r.ok()) {
      ended = r.status();
      break;
    }
    absl::SleepFor(absl::Milliseconds(20));
  }
  EXPECT_EQ(ended.code(), absl::StatusCode::kUnavailable) << ended;
  EXPECT_EQ(server->Wait(absl::Seconds(15)), 0);
  const std::string log = server->Log();
  EXPECT_THAT(log, HasSubstr("received SIGTERM"));
  // The stream ended by itself: nothing was left for the grace period to
  // cancel (the server logs when it has to). Not a clock check, which a
  // loaded machine's slow signal delivery would fail.
  EXPECT_THAT(log, Not(HasSubstr("grace period over")));
  EXPECT_THAT(log, HasSubstr("stopped"));
}

// A robot that pipelines its frames has the next one on the wire while the
// server answers the one before. Draining answers every frame the stream
// has read: ending after the first would leave the robot waiting for the
// second's result, and the server's reader waiting for the robot's next
// frame, until the grace period cancelled the stream.
TEST(ServerLimitsTest, SigtermAnswersEveryFrameTheStreamHasRead) {
  auto started = StartServerWithStream("pipelined");
  ASSERT_TRUE(started.ok()) << started.status();
  testing::ServerProcess* server = started->server.get();
  SessionStream* s = started->stream.get();

  server->Terminate();
  // Health goes NOT_SERVING the moment before streams are told to drain.
  auto health = grpc::health::v1::Health::NewStub(started->channel);
  bool serving = true;
  for (int i = 0; i < 400 && serving; ++i) {
    grpc::ClientContext ctx;
    grpc::health::v1::HealthCheckRequest req;
    grpc::health::v1::HealthCheckResponse resp;
    serving = health->Check(&ctx, req, &resp).ok() &&
              resp.status() == grpc::health::v1::HealthCheckResponse::SERVING;
    if (serving) absl::SleepFor(absl::Milliseconds(20));
  }
  ASSERT_FALSE(serving) << "SIGTERM never reached the server";

  // Frames of tokens, which the server never drops: each is answered or
  // refused, in order.
  FrameMaker maker;
  const v1::Frame first = maker.Next(&kStop);
  ASSERT_TRUE(s->Write(first));
  ASSERT_TRUE(s->Write(maker.Next(&kStop)));
  v1::FrameResult result;
  ASSERT_TRUE(s->Read(result)) << s->Finish();
  EXPECT_EQ(result.sequence(), first.sequence());
  if (s->Read(result)) {  // Unless the second came after the drain began.
    EXPECT_EQ(result.sequence(), first.sequence() + 1);
    s->Write(maker.Next(&kStop));
  }
  EXPECT_EQ(s->Finish().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(server->Wait(absl::Seconds(15)), 0);
  EXPECT_THAT(server->Log(), Not(HasSubstr("grace period over")));
}

// Start-up errors stop the server with the place of the fault.

// Starting with grammar file `text` exits 1 naming "path:line:" and `detail`.
void ExpectGrammarStopsTheServer(const std::string& text, int line,
                                 const std::string& detail) {
  const std::string path = testing::MakeTempDir() + "/g.textproto";
  WriteFile(path, text);
  testing::ExitResult r = testing::RunDiverlinkdToExit(
      {"--listen=127.0.0.1:0", "--grammar=g=" + path}, absl::Seconds(20));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.log, HasSubstr(absl::StrCat(path, ":", line, ":")));
  EXPECT_THAT(r.log, HasSubstr(detail));
}

TEST(ServerStartupTest, MalformedGrammarFileStopsTheServerWithFileLineColumn) {
  ExpectGrammarStopsTheServer(
      "name: \"broken\"\nstart: \"IDLE\"\n"
      "token { name: \"GO\" left: OK rigth: OK }\n",
      3, "rigth");
}

TEST(ServerStartupTest, GrammarWithASemanticFaultNamesItsLine) {
  ExpectGrammarStopsTheServer(
      "name: \"u\"\nstart: \"IDLE\"\n"
      "token { name: \"GO\" left: OK right: OK }\n"
      "state {\n  name: \"IDLE\"\n  on { token: \"STOP\" to: \"IDLE\" }\n}\n",
      6, "unknown token \"STOP\"");
}

TEST(ServerStartupTest, MalformedConfigFileStopsTheServerWithFileLineColumn) {
  const std::string path = testing::MakeTempDir() + "/diverlinkd.textproto";
  WriteFile(path, "hold_frames: 3\nmax_sesions: 4\n");
  testing::ExitResult r =
      testing::RunDiverlinkdToExit({"--config=" + path}, absl::Seconds(20));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.log, HasSubstr(path + ":2:"));
  EXPECT_THAT(r.log, HasSubstr("max_sesions"));
}

TEST(ServerStartupTest, OutOfRangeSettingIsNamed) {
  testing::ExitResult r = testing::RunDiverlinkdToExit(
      {"--listen=127.0.0.1:0", "--hold_frames=0"}, absl::Seconds(20));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.log, HasSubstr("hold_frames"));
}

TEST(ServerStartupTest, UnreadableDiverModelStopsTheServerNamingIt) {
  testing::ExitResult r = testing::RunDiverlinkdToExit(
      {"--listen=127.0.0.1:0", "--diver_model=/nonexistent/model.textproto"},
      absl::Seconds(20));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.log, HasSubstr("setting diver_model"));
  EXPECT_THAT(r.log, HasSubstr("/nonexistent/model.textproto"));
}

// Pipeline B, given by --gesture_detector: training_test's SSD layout
// example (hand-set weights: a white cell of an 8 x 6 grid is its class 1,
// a yellow one its class 2) with its classes named "five" and "ok", written
// beside its ONNX file in `dir`. Empty when the smoke run is absent.
std::string GestureDetectorExample(const std::string& dir,
                                   const char* class1 = "five",
                                   const char* class2 = "ok") {
  const std::string example =
      std::string(DIVERLINK_BINARY_DIR) + "/training-smoke/ssd";
  std::ifstream in(example + "/model.textproto");
  if (!in) return "";
  std::string text(std::istreambuf_iterator<char>(in), {});
  for (const auto& [from, to] :
       {std::pair<std::string, std::string>{"\"diver\"", class1},
        {"\"robot\"", class2}}) {
    text.replace(text.find(from), from.size(), "\"" + to + "\"");
  }
  std::filesystem::copy_file(example + "/model.onnx", dir + "/model.onnx");
  WriteFile(dir + "/model.textproto", text);
  return dir + "/model.textproto";
}

TEST(GestureDetectorTest, DetectorSessionReportsHandsOfTheDetector) {
  const std::string model = GestureDetectorExample(testing::MakeTempDir());
  if (model.empty()) GTEST_SKIP() << "no SSD layout example (training_test)";
  auto server = testing::ServerProcess::Start(
      {"--gesture_detector=" + model, "--hold_frames=2"});
  ASSERT_TRUE(server.ok()) << server.status();
  auto channel = grpc::CreateChannel((*server)->address(),
                                     grpc::InsecureChannelCredentials());
  auto stub = v1::DiverLink::NewStub(channel);
  v1::OpenSession open;
  open.set_session_id("pipeline-b");
  open.mutable_pipelines()->set_gesture_recognizer(
      v1::GESTURE_RECOGNIZER_DETECTOR);
  auto stream = SessionStream::Open(*stub, open, absl::Seconds(30));
  ASSERT_TRUE(stream.ok()) << stream.status();
  EXPECT_EQ((*stream)->opened().session().pipelines().gesture_recognizer(),
            v1::GESTURE_RECOGNIZER_DETECTOR);
  // The detector alone reads better with a vote (gesture_vote.h).
  EXPECT_EQ((*stream)->opened().session().pipelines().gesture_vote_frames(),
            static_cast<uint32_t>(perception::kDefaultVoteFrames));

  // A sim frame of a signing diver: the untrained example finds whatever
  // it finds, without error.
  auto simulation = sim::Simulation::Create(PoolSigner(1));
  ASSERT_TRUE(simulation.ok()) << simulation.status();
  sim::Renderer renderer(simulation->intrinsics(), simulation->environment());
  auto r = (*stream)->Send(
      JpegFrame(renderer.Render(simulation->At(0), 0, nullptr), 0));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->status().code(), 0) << r->status().message();

  // An "ok" on the image's right (the diver's left hand) and a "five" on
  // its left, held for two frames: the token {ok, 5} is seen.
  cv::Mat frame(480, 640, CV_8UC3, cv::Scalar(20, 20, 20));
  cv::rectangle(frame, cv::Rect(88, 168, 80, 80), cv::Scalar::all(255),
                cv::FILLED);
  cv::rectangle(frame, cv::Rect(488, 168, 80, 80), cv::Scalar(0, 230, 255),
                cv::FILLED);
  for (int f = 1; f <= 2; ++f) {
    r = (*stream)->Send(JpegFrame(frame, f));
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status().code(), 0) << r->status().message();
    ASSERT_EQ(r->hands_size(), 2);
    for (const v1::HandDetection& h : r->hands()) {
      EXPECT_EQ(h.source(), v1::DETECTION_SOURCE_DETECTOR);
      EXPECT_EQ(h.gesture(), h.side() == v1::HAND_SIDE_LEFT ? v1::GESTURE_OK
                                                            : v1::GESTURE_FIVE);
    }
    EXPECT_TRUE(r->has_observed_token());
  }
  // By default the setting's detector finds the hands and the gesture CNN
  // reads them: the same boxes as the detector's own (each on its session's
  // first frame, so that no earlier frame votes), with confidences in
  // (0, 1] (detector_gesture_recognizer_test checks how they are made).
  // A session that fails to open or to answer is an error, not a crash.
  auto first_frame = [&](const v1::OpenSession& asking)
      -> absl::StatusOr<std::pair<v1::PipelineConfig, v1::FrameResult>> {
    auto session = SessionStream::Open(*stub, asking, absl::Seconds(30));
    if (!session.ok()) return session.status();
    auto result = (*session)->Send(JpegFrame(frame, 0));
    if (!result.ok()) return result.status();
    if (result->status().code() != 0) {
      return absl::InternalError(result->status().message());
    }
    return std::make_pair((*session)->opened().session().pipelines(),
                          *std::move(result));
  };
  v1::OpenSession plain;
  plain.set_session_id("default-pipeline");
  const auto plain_first = first_frame(plain);
  ASSERT_TRUE(plain_first.ok()) << plain_first.status();
  const auto& [by_default, reread] = *plain_first;
  EXPECT_EQ(by_default.gesture_recognizer(),
            v1::GESTURE_RECOGNIZER_DETECTOR_CNN);
  EXPECT_EQ(by_default.gesture_vote_frames(),
            static_cast<uint32_t>(perception::kDefaultVoteFramesDetectorCnn));
  open.set_session_id("pipeline-b-first-frame");
  const auto b_first = first_frame(open);
  ASSERT_TRUE(b_first.ok()) << b_first.status();
  const v1::FrameResult& detected_only = b_first->second;
  ASSERT_EQ(reread.hands_size(), 2);
  ASSERT_EQ(detected_only.hands_size(), 2);
  for (const v1::HandDetection& h : reread.hands()) {
    const auto detected = std::find_if(
        detected_only.hands().begin(), detected_only.hands().end(),
        [&](const v1::HandDetection& d) { return d.side() == h.side(); });
    ASSERT_NE(detected, detected_only.hands().end());
    EXPECT_EQ(h.source(), v1::DETECTION_SOURCE_DETECTOR_CNN);
    EXPECT_FLOAT_EQ(h.box().x_min(), detected->box().x_min());
    EXPECT_FLOAT_EQ(h.box().y_max(), detected->box().y_max());
    EXPECT_GT(h.confidence(), 0);
    EXPECT_LE(h.confidence(), 1);
  }
  // The region pipeline is there for a session that asks.
  v1::OpenSession asking_for_a = plain;
  asking_for_a.set_session_id("pipeline-a");
  asking_for_a.mutable_pipelines()->set_gesture_recognizer(
      v1::GESTURE_RECOGNIZER_REGION_CNN);
  auto region = SessionStream::Open(*stub, asking_for_a, absl::Seconds(30));
  ASSERT_TRUE(region.ok()) << region.status();
  EXPECT_EQ((*region)->opened().session().pipelines().gesture_recognizer(),
            v1::GESTURE_RECOGNIZER_REGION_CNN);
  stream->reset();
  region->reset();
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

TEST(GestureDetectorTest, BadGestureDetectorStopsTheServerNamingTheSetting) {
  testing::ExitResult r = testing::RunDiverlinkdToExit(
      {"--listen=127.0.0.1:0", "--gesture_detector=/nonexistent/gd.textproto"},
      absl::Seconds(20));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.log, HasSubstr("setting gesture_detector"));
  EXPECT_THAT(r.log, HasSubstr("/nonexistent/gd.textproto"));

  // A detector of divers is not a gesture detector.
  const std::string divers =
      GestureDetectorExample(testing::MakeTempDir(), "diver", "robot");
  if (divers.empty()) GTEST_SKIP() << "no SSD layout example (training_test)";
  r = testing::RunDiverlinkdToExit(
      {"--listen=127.0.0.1:0", "--gesture_detector=" + divers},
      absl::Seconds(20));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.log, HasSubstr("setting gesture_detector"));
  EXPECT_THAT(r.log, HasSubstr("none is a gesture"));
}

TEST(GestureDetectorTest, GestureDetectorIsNoDiverModel) {
  const std::string gestures = GestureDetectorExample(testing::MakeTempDir());
  if (gestures.empty()) GTEST_SKIP() << "no SSD layout example (training_test)";
  testing::ExitResult r = testing::RunDiverlinkdToExit(
      {"--listen=127.0.0.1:0", "--diver_model=" + gestures}, absl::Seconds(20));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.log, HasSubstr("setting diver_model"));
  EXPECT_THAT(r.log, HasSubstr("none is \"diver\" or \"robot\""));
}

TEST(ServerStartupTest, AddressInUseIsReported) {
  auto first = testing::ServerProcess::Start({});
  ASSERT_TRUE(first.ok());
  testing::ExitResult r = testing::RunDiverlinkdToExit(
      {"--listen=" + (*first)->address()}, absl::Seconds(20));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.log, HasSubstr("cannot listen on " + (*first)->address()));
}

}  // namespace
}  // namespace diverlink
