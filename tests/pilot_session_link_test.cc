// SPDX-License-Identifier: Apache-2.0
//
// The pilot's session link against a real diverlinkd: a dropped stream is
// reopened under the same session id and the server resumes the decoder
// where it was; while the server is gone, sends fail fast instead of
// stalling the camera loop, and a server that stops answering, or a robot
// whose connection went silent, costs seconds, not minutes.

#include <signal.h>

#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/pilot/session_link.h"
#include "client/session_stream.h"
#include "common/mutex.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/server_process.h"
#include "tests/slowdown.h"

namespace diverlink::pilot {
namespace {

v1::Frame TokenFrame(uint64_t sequence, v1::Gesture left, v1::Gesture right) {
  v1::Frame f;
  f.set_sequence(sequence);
  f.mutable_capture_time()->set_seconds(1000 + static_cast<int64_t>(sequence));
  f.mutable_client_token()->set_left(left);
  f.mutable_client_token()->set_right(right);
  return f;
}

v1::OpenSession Open(const std::string& id) {
  v1::OpenSession open;
  open.set_session_id(id);
  open.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_NONE);
  open.mutable_pipelines()->set_gesture_recognizer(v1::GESTURE_RECOGNIZER_NONE);
  open.mutable_decoder()->set_hold_frames(2);
  return open;
}

TEST(PilotSessionLinkTest, ADroppedStreamResumesTheSessionWithItsDecoder) {
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  auto channel = grpc::CreateChannel((*server)->address(),
                                     grpc::InsecureChannelCredentials());
  std::vector<bool> opened;  // `resumed` of each open.
  std::vector<std::string> drops;
  ReconnectPolicy policy;
  policy.initial = absl::Milliseconds(50);
  SessionLink link(
      channel, Open("aqua-resume"), policy,
      [&opened](const v1::SessionOpened& o) { opened.push_back(o.resumed()); },
      [&drops](const absl::Status& s) { drops.emplace_back(s.ToString()); });

  // The diver signs STOP (held 2 frames).
  for (uint64_t seq : {1u, 2u}) {
    auto r = link.Send(TokenFrame(seq, v1::GESTURE_ZERO, v1::GESTURE_ZERO));
    ASSERT_TRUE(r.ok()) << r.status();
  }
  ASSERT_TRUE(link.connected());

  // The link drops: here another stream takes the session over, as the
  // server sees a robot that came back on a new connection.
  auto stub = v1::DiverLink::NewStub(channel);
  v1::OpenSession steal = Open("aqua-resume");
  steal.set_take_over(true);
  auto other = client::SessionStream::Open(*stub, steal);
  ASSERT_TRUE(other.ok()) << other.status();

  auto lost = link.Send(TokenFrame(3, v1::GESTURE_FIVE, v1::GESTURE_FIVE));
  EXPECT_FALSE(lost.ok());
  EXPECT_FALSE(link.connected());
  ASSERT_EQ(drops.size(), 1u);

  // After the backoff the link reopens the same session, decoder and all.
  absl::SleepFor(absl::Milliseconds(120));
  absl::StatusOr<v1::FrameResult> r;
  for (uint64_t seq : {4u, 5u}) {
    r = link.Send(TokenFrame(seq, v1::GESTURE_FIVE, v1::GESTURE_FIVE));
    ASSERT_TRUE(r.ok()) << r.status();
  }
  EXPECT_EQ(link.reconnects(), 1);
  ASSERT_EQ(opened.size(), 2u);
  EXPECT_FALSE(opened[0]);
  EXPECT_TRUE(opened[1]);
  // STOP from before the drop, HOVER after it.
  ASSERT_EQ(r->decoder().accepted_tokens_size(), 2);
  EXPECT_EQ(r->decoder().accepted_tokens(0).name(), "STOP");
  EXPECT_EQ(r->decoder().accepted_tokens(1).name(), "HOVER");
  EXPECT_EQ(link.session_id(), "aqua-resume");
  EXPECT_TRUE(link.Close().ok());
  other->reset();
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

TEST(PilotSessionLinkTest, WhileTheServerIsGoneSendsFailFastAndSayWhen) {
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  ReconnectPolicy policy;
  policy.initial = absl::Seconds(30);  // No retry during the test.
  policy.open_timeout = absl::Milliseconds(500) * testing::kSlowdown;
  SessionLink link(grpc::CreateChannel((*server)->address(),
                                       grpc::InsecureChannelCredentials()),
                   Open(""), policy, nullptr, nullptr);
  ASSERT_TRUE(
      link.Send(TokenFrame(1, v1::GESTURE_ZERO, v1::GESTURE_ZERO)).ok());
  EXPECT_FALSE(link.session_id().empty());  // The server chose one.
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();

  EXPECT_FALSE(
      link.Send(TokenFrame(2, v1::GESTURE_ZERO, v1::GESTURE_ZERO)).ok());
  auto again = link.Send(TokenFrame(3, v1::GESTURE_ZERO, v1::GESTURE_ZERO));
  EXPECT_EQ(again.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(again.status().message().find("next attempt in"), std::string::npos)
      << again.status();
}

// Why the robot hovers reaches the log once per kind of failure: an
// unreachable server is said once however often it is retried, and a
// different refusal (another stream holds the session) again.
TEST(PilotSessionLinkTest, FailedOpensAreToldOncePerReason) {
  auto server = testing::ServerProcess::Start({});
  ASSERT_TRUE(server.ok()) << server.status();
  auto channel = grpc::CreateChannel((*server)->address(),
                                     grpc::InsecureChannelCredentials());
  ReconnectPolicy policy;
  policy.initial = absl::ZeroDuration();  // Every send retries.
  policy.max = absl::ZeroDuration();
  policy.open_timeout = absl::Milliseconds(500) * testing::kSlowdown;
  SessionLink holder(channel, Open("held"), policy, nullptr, nullptr);
  ASSERT_TRUE(
      holder.Send(TokenFrame(1, v1::GESTURE_ZERO, v1::GESTURE_ZERO)).ok());

  std::vector<absl::StatusCode> told;
  SessionLink second(
      channel, Open("held"), policy, nullptr, nullptr,
      [&told](const absl::Status& s) { told.push_back(s.code()); });
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(second.Send(TokenFrame(1, v1::GESTURE_ZERO, v1::GESTURE_ZERO))
                  .status()
                  .code(),
              absl::StatusCode::kAlreadyExists);
  }
  EXPECT_THAT(told, ::testing::ElementsAre(absl::StatusCode::kAlreadyExists));

  auto gone =
      grpc::CreateChannel("127.0.0.1:1", grpc::InsecureChannelCredentials());
  told.clear();
  SessionLink unreachable(
      gone, Open("x"), policy, nullptr, nullptr,
      [&told](const absl::Status& s) { told.push_back(s.code()); });
  for (int i = 0; i < 3; ++i)
    EXPECT_FALSE(
        unreachable.Send(TokenFrame(1, v1::GESTURE_ZERO, v1::GESTURE_ZERO))
            .ok());
  EXPECT_THAT(told, ::testing::ElementsAre(absl::StatusCode::kUnavailable));
  EXPECT_TRUE(holder.Close().ok());
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// A DiverLink service that opens every session (or, hung earlier, answers
// no open) and then never answers a frame, as a hung server, or one behind
// a half-open connection, does. It gives up after a minute, so that a
// pilot without a timeout fails the test rather than hanging it.
class HungService final : public v1::DiverLink::Service {
 public:
  explicit HungService(bool answers_open) : answers_open_(answers_open) {}

  grpc::Status StreamSession(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::StreamSessionResponse,
                               v1::StreamSessionRequest>* stream) override {
    v1::StreamSessionRequest request;
    if (!stream->Read(&request)) return grpc::Status::OK;
    if (answers_open_) {
      v1::StreamSessionResponse response;
      response.mutable_opened()->mutable_session()->set_session_id(
          request.open().session_id());
      stream->Write(response);
    }
    const absl::Time give_up = absl::Now() + absl::Minutes(1);
    while (!context->IsCancelled() && absl::Now() < give_up) {
      absl::SleepFor(absl::Milliseconds(10));
    }
    {
      MutexLock lock(&mu_);
      ++streams_ended_;
      cancelled_ += context->IsCancelled();
    }
    return grpc::Status::OK;
  }

  // Streams that ended, and how many of them the client cancelled.
  int streams_ended() {
    MutexLock lock(&mu_);
    return streams_ended_;
  }
  int cancelled() {
    MutexLock lock(&mu_);
    return cancelled_;
  }

 private:
  const bool answers_open_;
  Mutex mu_;
  int streams_ended_ = 0;
  int cancelled_ = 0;
};

// A server that listens, so the channel connects, but never answers:
// without a bound on the open as well, the reopen after a dropped stream
// would block there until TCP gave up.
TEST(PilotSessionLinkTest, AnOpenThatIsNeverAnsweredFailsInTime) {
  HungService service(/*answers_open=*/false);
  testing::InProcessServer served = testing::ServeInProcess(service);
  ASSERT_NE(served.server, nullptr);
  ReconnectPolicy policy;
  policy.open_timeout = absl::Milliseconds(300) * testing::kSlowdown;
  std::vector<absl::Status> failures;
  {
    SessionLink link(
        grpc::CreateChannel(served.address, grpc::InsecureChannelCredentials()),
        Open("aqua-unanswered"), policy, nullptr, nullptr,
        [&failures](const absl::Status& s) { failures.push_back(s); });
    auto r = link.Send(TokenFrame(1, v1::GESTURE_ZERO, v1::GESTURE_ZERO));
    EXPECT_EQ(r.status().code(), absl::StatusCode::kDeadlineExceeded)
        << r.status();
    EXPECT_THAT(std::string(r.status().message()),
                ::testing::HasSubstr("did not answer the open within"));
    EXPECT_FALSE(link.connected());
  }
  ASSERT_EQ(failures.size(), 1u);
  served.server->Shutdown();
  EXPECT_EQ(service.streams_ended(), 1);
  EXPECT_EQ(service.cancelled(), 1);
}

// A server that stops answering drops the stream after result_timeout, as
// a broken link does, and the next send reopens the session: the camera
// loop is held up for the timeout, not until TCP gives up.
TEST(PilotSessionLinkTest, AResultThatNeverComesDropsTheStream) {
  HungService service(/*answers_open=*/true);
  testing::InProcessServer served = testing::ServeInProcess(service);
  ASSERT_NE(served.server, nullptr);
  ReconnectPolicy policy;
  policy.initial = absl::Milliseconds(1);
  policy.result_timeout = absl::Milliseconds(300) * testing::kSlowdown;
  int opens = 0;
  std::vector<absl::Status> drops;
  {
    SessionLink link(
        grpc::CreateChannel(served.address, grpc::InsecureChannelCredentials()),
        Open("aqua-hung"), policy,
        [&opens](const v1::SessionOpened&) { ++opens; },
        [&drops](const absl::Status& s) { drops.push_back(s); });
    for (uint64_t seq : {1u, 2u}) {
      auto r = link.Send(TokenFrame(seq, v1::GESTURE_ZERO, v1::GESTURE_ZERO));
      EXPECT_EQ(r.status().code(), absl::StatusCode::kDeadlineExceeded)
          << r.status();
      EXPECT_THAT(std::string(r.status().message()),
                  ::testing::HasSubstr("no result from diverlinkd within"));
      EXPECT_FALSE(link.connected());
      absl::SleepFor(absl::Milliseconds(5));
    }
    EXPECT_EQ(opens, 2);  // The second send reopened the session.
    EXPECT_EQ(link.reconnects(), 1);
    ASSERT_EQ(drops.size(), 2u);
    EXPECT_EQ(drops[0].code(), absl::StatusCode::kDeadlineExceeded);
  }
  served.server->Shutdown();
  EXPECT_EQ(service.streams_ended(), 2);
  EXPECT_EQ(service.cancelled(), 2);
}

// The robot loses power mid-dive: its connection goes silent without a
// close (here the proxy between robot and server is frozen with SIGSTOP).
// The restarted pilot's first open, which does not take over, is refused
// while the old stream looks attached; the server's keepalive pings then
// find the old connection dead, the session detaches, and the restarted
// pilot gets it back, decoder and all, seconds later rather than when TCP
// gives up.
TEST(PilotSessionLinkTest, ARestartedPilotGetsItsSessionBackOnceThePingsFail) {
  const std::string config = testing::MakeTempDir() + "/diverlinkd.textproto";
  // 0.5 s each (longer in the sanitizer builds).
  const int64_t ping_ms = 500 * testing::kSlowdown;
  const std::string ping =
      absl::StrCat("{ seconds: ", ping_ms / 1000,
                   " nanos: ", ping_ms % 1000 * 1'000'000, " }\n");
  std::ofstream(config) << "keepalive_time " << ping << "keepalive_timeout "
                        << ping;
  auto server = testing::ServerProcess::Start({"--config=" + config});
  ASSERT_TRUE(server.ok()) << server.status();
  auto proxy = testing::ServerProcess::StartProgram(
      std::string(DIVERLINK_BINARY_DIR) + "/tests/diverlink-impair",
      {"--target=" + (*server)->address(), "--latency_ms=0", "--jitter_ms=0",
       "--rate_kbit=0", "--cut_every_s=0"});
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  ReconnectPolicy policy;
  policy.initial = absl::Milliseconds(100);
  policy.max = absl::Milliseconds(200);
  auto before = std::make_unique<SessionLink>(
      grpc::CreateChannel((*proxy)->address(),
                          grpc::InsecureChannelCredentials()),
      Open("aqua-reboot"), policy, nullptr, nullptr);
  for (uint64_t seq : {1u, 2u}) {
    auto r = before->Send(TokenFrame(seq, v1::GESTURE_ZERO, v1::GESTURE_ZERO));
    ASSERT_TRUE(r.ok()) << r.status();
  }
  ASSERT_EQ(kill((*proxy)->pid(), SIGSTOP), 0);

  std::vector<absl::Status> refusals;
  std::vector<bool> opened;  // `resumed` of each open.
  SessionLink after(
      grpc::CreateChannel((*server)->address(),
                          grpc::InsecureChannelCredentials()),
      Open("aqua-reboot"), policy,
      [&opened](const v1::SessionOpened& o) { opened.push_back(o.resumed()); },
      nullptr, [&refusals](const absl::Status& s) { refusals.push_back(s); });
  // One frame, sent until it gets through: a refused one never reached the
  // decoder, and a later capture time each try would soon pass the
  // decoder's abandon timeout.
  absl::StatusOr<v1::FrameResult> r = absl::UnknownError("not sent");
  const absl::Time give_up =
      absl::Now() + absl::Seconds(20) * testing::kSlowdown;
  while (!r.ok() && absl::Now() < give_up) {
    r = after.Send(TokenFrame(3, v1::GESTURE_FIVE, v1::GESTURE_FIVE));
    if (!r.ok()) absl::SleepFor(absl::Milliseconds(50));
  }
  ASSERT_TRUE(r.ok()) << "still refused: " << r.status();
  ASSERT_FALSE(refusals.empty());
  EXPECT_EQ(refusals[0].code(), absl::StatusCode::kAlreadyExists)
      << refusals[0];
  EXPECT_THAT(opened, ::testing::ElementsAre(true));
  ASSERT_EQ(r->decoder().accepted_tokens_size(), 1);
  EXPECT_EQ(r->decoder().accepted_tokens(0).name(), "STOP");

  // The old link's stream ends once its proxy is gone.
  (*proxy)->Kill();
  before.reset();
  EXPECT_TRUE(after.Close().ok());
  EXPECT_EQ((*server)->Stop(), 0) << (*server)->Log();
}

// The channel's own backoff is held to the pilot's: gRPC's default grows
// to 120 s, which would keep a robot hovering that long after its server
// came back.
TEST(PilotSessionLinkTest, TheChannelsBackoffIsTheReconnectPolicys) {
  ReconnectPolicy policy;
  policy.initial = absl::Milliseconds(200);
  policy.max = absl::Seconds(5);
  const grpc::ChannelArguments arguments = ChannelArgumentsFor(policy);
  const grpc_channel_args args = arguments.c_channel_args();
  std::map<std::string, int> set;
  for (size_t i = 0; i < args.num_args; ++i) {
    if (args.args[i].type == GRPC_ARG_INTEGER)
      set[args.args[i].key] = args.args[i].value.integer;
  }
  EXPECT_EQ(set[GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS], 200);
  EXPECT_EQ(set[GRPC_ARG_MIN_RECONNECT_BACKOFF_MS], 200);
  EXPECT_EQ(set[GRPC_ARG_MAX_RECONNECT_BACKOFF_MS], 5000);
}

}  // namespace
}  // namespace diverlink::pilot
