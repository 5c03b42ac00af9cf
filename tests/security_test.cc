// SPDX-License-Identifier: Apache-2.0
//
// diverlinkd's access control against the real binary, over TLS and over
// mutual TLS with a throwaway CA (tests/tls/make-certs.sh): every RPC
// without a token, or with an unknown one, is UNAUTHENTICATED; each role
// (pilot, console, operating console, admin) is allowed exactly where the
// access file says and refused with PERMISSION_DENIED everywhere else; a
// refused call changes nothing; mTLS turns away clients without a
// certificate the CA signed; no token ever reaches the log.

#include <sys/stat.h>

#include <cstdlib>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/connection.h"
#include "client/session_stream.h"
#include "diverlink/v1/diverlink.grpc.pb.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/server_process.h"

namespace diverlink {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// identity -> token; the access file gives each its role.
const std::map<std::string, std::string>& Tokens() {
  static const auto* tokens = new std::map<std::string, std::string>{
      {"pilot-1", "pilot-one-4f1c9a7e2b6d8035"},
      {"pilot-2", "pilot-two-9b3e71c0d5a2f468"},
      {"watcher", "watcher-c8d2e4f6a1b3950e"},
      {"operator", "operator-71a9c3e5b2d4f680"},
      {"admin", "admin-e3b5d7f9a2c4e6081b3d"},
      {"pilot-any", "pilot-any-0d2f4b6a8c1e3957"},
  };
  return *tokens;
}

constexpr char kAccessFile[] = R"(
credential { identity: "pilot-1" role: PILOT token: "pilot-one-4f1c9a7e2b6d8035" robots: "aqua-1" }
credential { identity: "pilot-2" role: PILOT token: "pilot-two-9b3e71c0d5a2f468" robots: "aqua-2" }
credential { identity: "watcher" role: CONSOLE token: "watcher-c8d2e4f6a1b3950e" }
credential { identity: "operator" role: CONSOLE token: "operator-71a9c3e5b2d4f680"
             robots: "aqua-1" may_operate: true }
credential { identity: "admin" role: ADMIN token: "admin-e3b5d7f9a2c4e6081b3d" }
credential { identity: "pilot-any" role: PILOT token: "pilot-any-0d2f4b6a8c1e3957" robots: "*" }
)";

enum class Transport { kTls, kMutualTls };

class SecurityTest : public ::testing::TestWithParam<Transport> {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir();
    ASSERT_EQ(std::system(absl::StrCat(DIVERLINK_SOURCE_DIR,
                                       "/tests/tls/make-certs.sh ", dir_,
                                       " > /dev/null")
                              .c_str()),
              0)
        << "openssl is needed (deploy/bootstrap.sh installs it)";
    const std::string access = dir_ + "/access.textproto";
    std::ofstream(access) << kAccessFile;
    ASSERT_EQ(chmod(access.c_str(), 0600), 0);
    for (const auto& [identity, token] : Tokens()) {
      std::ofstream(TokenFile(identity)) << token << "\n";
    }
    std::ofstream(dir_ + "/diverlinkd.textproto")
        << "max_sessions_per_identity: 3\n";
    std::vector<std::string> args = {
        "--config=" + dir_ + "/diverlinkd.textproto",
        "--tls_cert=" + dir_ + "/server.pem",
        "--tls_key=" + dir_ + "/server.key", "--access_file=" + access};
    if (GetParam() == Transport::kMutualTls)
      args.push_back("--tls_client_ca=" + dir_ + "/ca.pem");
    auto server = testing::ServerProcess::Start(args);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
  }

  void TearDown() override {
    if (server_ == nullptr) return;
    const std::string log = server_->Log();
    for (const auto& [identity, token] : Tokens()) {
      EXPECT_THAT(log, Not(HasSubstr(token))) << "the log holds a token";
    }
    EXPECT_EQ(server_->Stop(), 0) << log;
  }

  std::string TokenFile(const std::string& identity) const {
    return dir_ + "/" + identity + ".token";
  }

  // A stub as `identity` ("": no token), with the client certificate when
  // the server asks for one.
  std::unique_ptr<v1::DiverLink::Stub> As(const std::string& identity) {
    client::ConnectionOptions options;
    options.address = server_->address();
    options.tls_ca_file = dir_ + "/ca.pem";
    if (GetParam() == Transport::kMutualTls) {
      options.tls_cert_file = dir_ + "/client.pem";
      options.tls_key_file = dir_ + "/client.key";
    }
    if (!identity.empty()) options.token_file = TokenFile(identity);
    auto channel = client::OpenChannel(options);
    EXPECT_TRUE(channel.ok()) << channel.status();
    return v1::DiverLink::NewStub(*channel);
  }

  static v1::OpenSession OpenFor(const std::string& session,
                                 const std::string& robot,
                                 bool take_over = false) {
    v1::OpenSession open;
    open.set_session_id(session);
    open.mutable_robot()->set_robot_id(robot);
    open.set_take_over(take_over);
    open.mutable_pipelines()->set_diver_detector(v1::DIVER_DETECTOR_NONE);
    open.mutable_pipelines()->set_gesture_recognizer(
        v1::GESTURE_RECOGNIZER_NONE);
    open.mutable_decoder()->set_hold_frames(2);
    return open;
  }

  static absl::StatusCode OpenCode(v1::DiverLink::Stub& stub,
                                   const v1::OpenSession& open) {
    auto stream = client::SessionStream::Open(stub, open, absl::Seconds(10));
    if (stream.ok()) (void)(*stream)->Finish();
    return stream.status().code();
  }

  // Each session RPC on `name`, by its gRPC status code.
  static std::map<std::string, grpc::StatusCode> SessionCalls(
      v1::DiverLink::Stub& stub, const std::string& name) {
    std::map<std::string, grpc::StatusCode> codes;
    auto deadline = [](grpc::ClientContext& c) {
      c.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(10)));
    };
    {
      grpc::ClientContext c;
      deadline(c);
      v1::GetSessionRequest r;
      r.set_name(name);
      v1::Session s;
      codes["get"] = stub.GetSession(&c, r, &s).error_code();
    }
    {
      grpc::ClientContext c;
      deadline(c);
      v1::WatchSessionRequest r;
      r.set_name(name);
      auto reader = stub.WatchSession(&c, r);
      v1::WatchSessionResponse first;
      if (reader->Read(&first)) {
        codes["watch"] = grpc::StatusCode::OK;
        c.TryCancel();
        (void)reader->Finish();
      } else {
        codes["watch"] = reader->Finish().error_code();
      }
    }
    {
      grpc::ClientContext c;
      deadline(c);
      v1::UpdateSessionRequest r;
      r.mutable_session()->set_name(name);
      r.mutable_session()->mutable_decoder_config()->set_hold_frames(3);
      r.mutable_update_mask()->add_paths("decoder_config.hold_frames");
      v1::Session s;
      codes["update"] = stub.UpdateSession(&c, r, &s).error_code();
    }
    {
      grpc::ClientContext c;
      deadline(c);
      v1::ResetSessionRequest r;
      r.set_name(name);
      v1::Session s;
      codes["reset"] = stub.ResetSession(&c, r, &s).error_code();
    }
    return codes;
  }

  static grpc::StatusCode List(v1::DiverLink::Stub& stub,
                               std::vector<std::string>* ids = nullptr) {
    grpc::ClientContext c;
    v1::ListSessionsRequest r;
    v1::ListSessionsResponse response;
    const grpc::Status status = stub.ListSessions(&c, r, &response);
    if (ids != nullptr) {
      for (const v1::Session& s : response.sessions())
        ids->push_back(s.session_id());
    }
    return status.error_code();
  }

  static grpc::StatusCode Close(v1::DiverLink::Stub& stub,
                                const std::string& name) {
    grpc::ClientContext c;
    v1::CloseSessionRequest r;
    r.set_name(name);
    google::protobuf::Empty e;
    return stub.CloseSession(&c, r, &e).error_code();
  }

  static grpc::StatusCode Analyze(v1::DiverLink::Stub& stub) {
    grpc::ClientContext c;
    v1::AnalyzeImageRequest r;  // No image: past the checks, INVALID_ARGUMENT.
    v1::AnalyzeImageResponse response;
    return stub.AnalyzeImage(&c, r, &response).error_code();
  }

  std::string dir_;
  std::unique_ptr<testing::ServerProcess> server_;
};

TEST_P(SecurityTest, CallsWithoutAKnownTokenAreUnauthenticated) {
  auto pilot = As("pilot-1");
  auto stream = client::SessionStream::Open(*pilot, OpenFor("s1", "aqua-1"),
                                            absl::Seconds(10));
  ASSERT_TRUE(stream.ok()) << stream.status();

  // A token file with a wrong token, and no token at all.
  std::ofstream(TokenFile("nobody")) << "pilot-one-4f1c9a7e2b6d8036\n";
  for (const std::string& who : {std::string(), std::string("nobody")}) {
    auto stub = As(who);
    EXPECT_EQ(OpenCode(*stub, OpenFor("s9", "aqua-1")),
              absl::StatusCode::kUnauthenticated)
        << who;
    for (const auto& [call, code] : SessionCalls(*stub, "sessions/s1")) {
      EXPECT_EQ(code, grpc::StatusCode::UNAUTHENTICATED) << call << " " << who;
    }
    EXPECT_EQ(List(*stub), grpc::StatusCode::UNAUTHENTICATED) << who;
    EXPECT_EQ(Close(*stub, "sessions/s1"), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(Analyze(*stub), grpc::StatusCode::UNAUTHENTICATED) << who;
  }
  // Nothing was lost: the session is there, and its robot streams on.
  v1::Frame frame;
  frame.set_sequence(1);
  auto result = (*stream)->Send(frame);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->status().code(), 0);
  EXPECT_TRUE((*stream)->Finish().ok());
}

TEST_P(SecurityTest, EachRoleIsAllowedWhereTheAccessFileSaysAndNowhereElse) {
  auto pilot1 = As("pilot-1");
  auto pilot2 = As("pilot-2");
  auto watcher = As("watcher");
  auto op = As("operator");
  auto admin = As("admin");
  auto s1 = client::SessionStream::Open(*pilot1, OpenFor("s1", "aqua-1"),
                                        absl::Seconds(10));
  ASSERT_TRUE(s1.ok()) << s1.status();
  auto s2 = client::SessionStream::Open(*pilot2, OpenFor("s2", "aqua-2"),
                                        absl::Seconds(10));
  ASSERT_TRUE(s2.ok()) << s2.status();
  // pilot-1 half-signs an instruction: STOP accepted.
  v1::Frame frame;
  uint64_t sequence = 0;
  for (int i = 0; i < 2; ++i) {
    frame.set_sequence(++sequence);
    frame.mutable_client_token()->set_left(v1::GESTURE_ZERO);
    frame.mutable_client_token()->set_right(v1::GESTURE_ZERO);
    ASSERT_TRUE((*s1)->Send(frame).ok());
  }

  // Pilots: their own robots only, never another's session.
  EXPECT_EQ(OpenCode(*pilot1, OpenFor("s3", "aqua-2")),
            absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(OpenCode(*pilot2, OpenFor("s1", "aqua-2", true)),
            absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(OpenCode(*pilot2, OpenFor("s1", "aqua-1", true)),
            absl::StatusCode::kPermissionDenied);
  // Even one that may stream for any robot cannot take over another's.
  EXPECT_EQ(OpenCode(*As("pilot-any"), OpenFor("s1", "aqua-1", true)),
            absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(List(*pilot1), grpc::StatusCode::PERMISSION_DENIED);
  auto own = SessionCalls(*pilot1, "sessions/s1");
  EXPECT_EQ(own["get"], grpc::StatusCode::OK);
  EXPECT_EQ(own["watch"], grpc::StatusCode::OK);
  EXPECT_EQ(own["update"], grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(own["reset"], grpc::StatusCode::PERMISSION_DENIED);
  for (const auto& [call, code] : SessionCalls(*pilot2, "sessions/s1")) {
    EXPECT_EQ(code, grpc::StatusCode::PERMISSION_DENIED) << call;
  }
  EXPECT_EQ(Close(*pilot2, "sessions/s1"), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Analyze(*pilot1), grpc::StatusCode::INVALID_ARGUMENT);

  // A console: lists and watches everything, operates nothing, streams
  // nothing.
  std::vector<std::string> seen;
  EXPECT_EQ(List(*watcher, &seen), grpc::StatusCode::OK);
  EXPECT_EQ(seen, (std::vector<std::string>{"s1", "s2"}));
  auto watched = SessionCalls(*watcher, "sessions/s1");
  EXPECT_EQ(watched["get"], grpc::StatusCode::OK);
  EXPECT_EQ(watched["watch"], grpc::StatusCode::OK);
  EXPECT_EQ(watched["update"], grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(watched["reset"], grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Close(*watcher, "sessions/s1"),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(OpenCode(*watcher, OpenFor("s4", "aqua-1")),
            absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(Analyze(*watcher), grpc::StatusCode::PERMISSION_DENIED);

  // Every refusal above left s1 as it was: STOP still accepted, hold 2.
  {
    grpc::ClientContext c;
    v1::GetSessionRequest r;
    r.set_name("sessions/s1");
    v1::Session s;
    ASSERT_TRUE(admin->GetSession(&c, r, &s).ok());
    EXPECT_EQ(s.decoder().accepted_tokens_size(), 1);
    EXPECT_EQ(s.decoder_config().hold_frames(), 2u);
    EXPECT_EQ(s.state(), v1::Session::ATTACHED);
  }

  // The operating console: its robot's sessions, and operating them.
  seen.clear();
  EXPECT_EQ(List(*op, &seen), grpc::StatusCode::OK);
  EXPECT_EQ(seen, (std::vector<std::string>{"s1"}));
  for (const auto& [call, code] : SessionCalls(*op, "sessions/s1")) {
    EXPECT_EQ(code, grpc::StatusCode::OK) << call;
  }
  for (const auto& [call, code] : SessionCalls(*op, "sessions/s2")) {
    EXPECT_EQ(code, grpc::StatusCode::PERMISSION_DENIED) << call;
  }

  // The admin: everything, on every session.
  seen.clear();
  EXPECT_EQ(List(*admin, &seen), grpc::StatusCode::OK);
  EXPECT_EQ(seen.size(), 2u);
  for (const auto& [call, code] : SessionCalls(*admin, "sessions/s2")) {
    EXPECT_EQ(code, grpc::StatusCode::OK) << call;
  }
  EXPECT_EQ(Analyze(*admin), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(Close(*admin, "sessions/s2"), grpc::StatusCode::OK);
  EXPECT_EQ(Close(*pilot1, "sessions/s1"), grpc::StatusCode::OK);
  (void)(*s1)->Finish();
  (void)(*s2)->Finish();

  const std::string log = server_->Log();
  EXPECT_THAT(log,
              HasSubstr("\"pilot-2\" may not stream for robot \"aqua-1\""));
  EXPECT_THAT(log, HasSubstr("\"pilot-any\" may not resume or take over"));
}

TEST_P(SecurityTest,
       TlsTakesClientsThatTrustTheServerMutualTlsOnlyCertifiedOnes) {
  client::ConnectionOptions options;
  options.address = server_->address();
  options.tls_ca_file = dir_ + "/ca.pem";
  options.token_file = TokenFile("admin");
  auto no_cert = client::OpenChannel(options);
  ASSERT_TRUE(no_cert.ok());
  options.tls_cert_file = dir_ + "/rogue-client.pem";
  options.tls_key_file = dir_ + "/rogue-client.key";
  auto rogue = client::OpenChannel(options);
  ASSERT_TRUE(rogue.ok());
  // Plaintext to a TLS server never gets through either.
  options = client::ConnectionOptions();
  options.address = server_->address();
  options.token_file = TokenFile("admin");
  auto plain = client::OpenChannel(options);
  ASSERT_TRUE(plain.ok());

  const bool mutual = GetParam() == Transport::kMutualTls;
  for (auto* channel : {&*no_cert, &*rogue, &*plain}) {
    auto stub = v1::DiverLink::NewStub(*channel);
    grpc::ClientContext c;
    c.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(5)));
    v1::ListSessionsRequest r;
    v1::ListSessionsResponse response;
    const grpc::StatusCode code =
        stub->ListSessions(&c, r, &response).error_code();
    // Server-side TLS takes any client that trusts the server.
    const bool should_pass = !mutual && channel != &*plain;
    if (should_pass) {
      EXPECT_EQ(code, grpc::StatusCode::OK);
    } else {
      EXPECT_EQ(code, grpc::StatusCode::UNAVAILABLE);
    }
  }
}

TEST_P(SecurityTest, OneIdentityCannotTakeEverySessionSlot) {
  auto greedy = As("pilot-any");
  std::vector<std::unique_ptr<client::SessionStream>> held;
  for (int i = 0; i < 3; ++i) {
    auto s = client::SessionStream::Open(
        *greedy, OpenFor(absl::StrCat("g", i), "aqua-9"), absl::Seconds(10));
    ASSERT_TRUE(s.ok()) << s.status();
    held.push_back(*std::move(s));
  }
  auto fourth = client::SessionStream::Open(*greedy, OpenFor("g3", "aqua-9"),
                                            absl::Seconds(10));
  EXPECT_EQ(fourth.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(fourth.status().message()),
              HasSubstr("max_sessions_per_identity 3"));
  // Another identity still gets a session, and the greedy one's streams go
  // on.
  auto other = client::SessionStream::Open(
      *As("pilot-1"), OpenFor("s1", "aqua-1"), absl::Seconds(10));
  EXPECT_TRUE(other.ok()) << other.status();
  v1::Frame frame;
  frame.set_sequence(1);
  for (auto& s : held) {
    auto r = s->Send(frame);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->status().code(), 0);
  }
}

INSTANTIATE_TEST_SUITE_P(Transports, SecurityTest,
                         ::testing::Values(Transport::kTls,
                                           Transport::kMutualTls),
                         [](const auto& param_info) {
                           return param_info.param == Transport::kTls
                                      ? "Tls"
                                      : "MutualTls";
                         });

// A "--noX" flag overrides the config file's X like "--X=false" does: it
// was taken for a flag named "noX" and dropped, so a config allowing
// plaintext remote access stayed in force. Flags from a --flagfile would be
// dropped the same way, so the server refuses the option.
TEST(SecurityStartTest, ANegatedFlagOverridesTheConfigFile) {
  const std::string config = testing::MakeTempDir() + "/diverlinkd.textproto";
  std::ofstream(config) << "allow_insecure_remote: true\n";
  for (const char* off :
       {"--noallow_insecure_remote", "--allow_insecure_remote=false"}) {
    auto r = testing::RunDiverlinkdToExit(
        {"--config=" + config, "--listen=0.0.0.0:0", off}, absl::Seconds(30));
    EXPECT_EQ(r.exit_code, 1) << off << ": " << r.log;
    EXPECT_THAT(r.log, HasSubstr("allow_insecure_remote")) << off;
  }
  auto flagfile = testing::RunDiverlinkdToExit(
      {"--flagfile=" + config, "--listen=127.0.0.1:0"}, absl::Seconds(30));
  EXPECT_EQ(flagfile.exit_code, 2) << flagfile.log;
  EXPECT_THAT(flagfile.log, HasSubstr("--flagfile is not supported"));
}

// Start-up refusals: each names the problem, none repeats a token.
TEST(SecurityStartTest, UnsafeSettingsStopTheServerBeforeItServes) {
  const std::string dir = testing::MakeTempDir();
  auto remote =
      testing::RunDiverlinkdToExit({"--listen=0.0.0.0:0"}, absl::Seconds(30));
  EXPECT_EQ(remote.exit_code, 1);
  EXPECT_THAT(remote.log, HasSubstr("allow_insecure_remote"));

  const std::string readable = dir + "/access.textproto";
  std::ofstream(readable) << kAccessFile;
  ASSERT_EQ(chmod(readable.c_str(), 0644), 0);
  auto shared = testing::RunDiverlinkdToExit({"--access_file=" + readable},
                                             absl::Seconds(30));
  EXPECT_EQ(shared.exit_code, 1);
  EXPECT_THAT(shared.log, HasSubstr("chmod 600"));

  const std::string weak = dir + "/weak.textproto";
  std::ofstream(weak) << "credential { identity: \"p\" role: PILOT token: "
                         "\"s3cr3t\" robots: \"*\" }\n";
  ASSERT_EQ(chmod(weak.c_str(), 0600), 0);
  auto short_token = testing::RunDiverlinkdToExit({"--access_file=" + weak},
                                                  absl::Seconds(30));
  EXPECT_EQ(short_token.exit_code, 1);
  EXPECT_THAT(short_token.log, HasSubstr("credential 1 (\"p\")"));
  EXPECT_THAT(short_token.log, HasSubstr("at least 16"));
  EXPECT_THAT(short_token.log, Not(HasSubstr("s3cr3t")));

  auto half_tls = testing::RunDiverlinkdToExit(
      {"--tls_cert=" + dir + "/server.pem"}, absl::Seconds(30));
  EXPECT_EQ(half_tls.exit_code, 1);
  EXPECT_THAT(half_tls.log, HasSubstr("needs both cert_file and key_file"));
}

}  // namespace
}  // namespace diverlink
