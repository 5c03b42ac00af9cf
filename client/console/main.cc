// SPDX-License-Identifier: Apache-2.0
//
// diverlink-console: the topside operator's view of the robots' sessions.
//
//   diverlink-console [--server=HOST:PORT] list
//   diverlink-console [--server=HOST:PORT] watch SESSION [--json]
//                     [--record=FILE.avi|FILE.mp4]
//   diverlink-console [--server=HOST:PORT] reset SESSION
//   diverlink-console [--server=HOST:PORT] set-hold SESSION FRAMES
//   diverlink-console [--server=HOST:PORT] close SESSION
//   diverlink-console [--server=HOST:PORT] health
//
// `watch` refreshes a screen in place when standard output is a terminal,
// and prints one line per result otherwise (or one JSON object per result
// with --json). It ends when the session is closed or the server goes.
// With --record it asks the server for downscaled previews at a capped rate
// and writes them, annotated with the results, as a video.

#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "client/connection_flags.h"
#include "client/console/record.h"
#include "client/console/view.h"
#include "client/session_stream.h"
#include "common/proto_time.h"
#include "diverlink/v1/diverlink.grpc.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"

ABSL_FLAG(std::string, server, "127.0.0.1:50051",
          "diverlinkd address (host:port or unix:/path).");
ABSL_FLAG(bool, json, false, "watch: one JSON object per result.");
ABSL_FLAG(int, width, 0, "watch: screen width (0: the terminal's, or 80).");
ABSL_FLAG(int, height, 0, "watch: screen height (0: the terminal's, or 24).");
ABSL_FLAG(std::string, record, "",
          "watch: write the previews, annotated with the results, to this "
          ".avi or .mp4 file.");
ABSL_FLAG(int, preview_side, 320,
          "watch --record: longest side of the previews the server sends.");
ABSL_FLAG(double, preview_fps, 5,
          "watch --record: previews per second of capture time, and the "
          "video's frame rate.");

namespace diverlink::console {
namespace {

using client::FromGrpc;

std::string Name(const std::string& id) { return "sessions/" + id; }

absl::Status List(v1::DiverLink::Stub& stub) {
  std::string token;
  std::printf("%-20s %-12s %-9s %-8s %7s %9s  %s\n", "SESSION", "ROBOT",
              "STATE", "DETECTOR", "FPS", "LATENCY", "DECODER");
  do {
    grpc::ClientContext context;
    v1::ListSessionsRequest request;
    request.set_page_token(token);
    v1::ListSessionsResponse response;
    if (absl::Status s =
            FromGrpc(stub.ListSessions(&context, request, &response));
        !s.ok()) {
      return s;
    }
    for (const v1::Session& s : response.sessions()) {
      std::printf(
          "%-20s %-12s %-9s %-8s %7.1f %7.1fms  %s (%d tokens)\n",
          s.session_id().c_str(), s.robot().robot_id().c_str(),
          v1::Session::State_Name(s.state()).c_str(),
          v1::DiverDetector_Name(s.pipelines().diver_detector())
              .substr(15)
              .c_str(),
          s.stats().frames_per_second(),
          absl::ToDoubleMilliseconds(FromProto(s.stats().mean_latency())),
          s.decoder().state().c_str(), s.decoder().accepted_tokens_size());
    }
    token = response.next_page_token();
  } while (!token.empty());
  return absl::OkStatus();
}

absl::Status Watch(v1::DiverLink::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  client::RouteToSession(context, id);
  v1::WatchSessionRequest request;
  request.set_name(Name(id));
  std::unique_ptr<VideoRecorder> recorder;
  if (const std::string path = absl::GetFlag(FLAGS_record); !path.empty()) {
    if (absl::GetFlag(FLAGS_preview_side) < 1) {
      return absl::InvalidArgumentError("--preview_side: must be at least 1");
    }
    auto created =
        VideoRecorder::Create(path, absl::GetFlag(FLAGS_preview_fps));
    if (!created.ok()) return created.status();
    recorder = *std::move(created);
    request.mutable_preview()->set_max_side(
        static_cast<uint32_t>(absl::GetFlag(FLAGS_preview_side)));
    request.mutable_preview()->set_max_fps(
        static_cast<float>(absl::GetFlag(FLAGS_preview_fps)));
  }
  auto reader = stub.WatchSession(&context, request);
  const bool live = !absl::GetFlag(FLAGS_json) && isatty(STDOUT_FILENO);
  const int width =
      absl::GetFlag(FLAGS_width) > 0 ? absl::GetFlag(FLAGS_width) : 80;
  const int height =
      absl::GetFlag(FLAGS_height) > 0 ? absl::GetFlag(FLAGS_height) : 24;
  SessionView view;
  v1::WatchSessionResponse message;
  absl::Time last_draw = absl::InfinitePast();
  google::protobuf::util::JsonPrintOptions json;
  while (reader->Read(&message)) {
    if (message.has_session()) {
      view.OnSession(message.session());
      continue;
    }
    view.OnResult(message.result(), message.dropped_results());
    if (recorder != nullptr && !message.preview_jpeg().empty()) {
      if (absl::Status s =
              recorder->Add(message.preview_jpeg(), message.result(),
                            view.last_instruction());
          !s.ok()) {
        // A bad preview costs its frame of the video, not the watch.
        std::fprintf(stderr, "diverlink-console: %s\n",
                     std::string(s.message()).c_str());
      }
    }
    if (absl::GetFlag(FLAGS_json)) {
      std::string line;
      // A FrameResult always converts; an empty object would say otherwise.
      (void)google::protobuf::util::MessageToJsonString(message.result(), &line,
                                                        json);
      std::printf("%s\n", line.empty() ? "{}" : line.c_str());
    } else if (!live) {
      std::printf("%s\n", view.Line().c_str());
    } else if (absl::Now() - last_draw > absl::Milliseconds(100) ||
               message.result().has_instruction()) {
      // Redraw in place, at most ten times a second.
      std::string screen = "\x1b[H\x1b[2J";
      for (const std::string& line : view.Screen(width, height - 1)) {
        absl::StrAppend(&screen, line, "\n");
      }
      std::fputs(screen.c_str(), stdout);
      last_draw = absl::Now();
    }
    std::fflush(stdout);
  }
  const absl::Status status = FromGrpc(reader->Finish());
  if (recorder != nullptr) {
    recorder->Close();
    if (recorder->frames() > 0) {
      std::fprintf(stderr, "diverlink-console: recorded %d frames to %s\n",
                   recorder->frames(), recorder->path().c_str());
    } else {
      std::fprintf(stderr,
                   "diverlink-console: no previews came (frames without "
                   "images?); %s not written\n",
                   recorder->path().c_str());
    }
  }
  return status;
}

absl::Status Reset(v1::DiverLink::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  client::RouteToSession(context, id);
  v1::ResetSessionRequest request;
  request.set_name(Name(id));
  v1::Session session;
  if (absl::Status s = FromGrpc(stub.ResetSession(&context, request, &session));
      !s.ok()) {
    return s;
  }
  std::printf("%s: decoder reset, now %s\n", id.c_str(),
              session.decoder().state().c_str());
  return absl::OkStatus();
}

absl::Status SetHold(v1::DiverLink::Stub& stub, const std::string& id,
                     const std::string& frames_text) {
  int frames;
  if (!absl::SimpleAtoi(frames_text, &frames) || frames < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "set-hold: FRAMES must be a whole number of at least 1, got \"",
        frames_text, "\""));
  }
  grpc::ClientContext context;
  client::RouteToSession(context, id);
  v1::UpdateSessionRequest request;
  request.mutable_session()->set_name(Name(id));
  request.mutable_session()->mutable_decoder_config()->set_hold_frames(
      static_cast<uint32_t>(frames));
  request.mutable_update_mask()->add_paths("decoder_config.hold_frames");
  v1::Session session;
  if (absl::Status s =
          FromGrpc(stub.UpdateSession(&context, request, &session));
      !s.ok()) {
    return s;
  }
  std::printf("%s: a token is now accepted after %u frames\n", id.c_str(),
              session.decoder_config().hold_frames());
  return absl::OkStatus();
}

absl::Status Close(v1::DiverLink::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  client::RouteToSession(context, id);
  v1::CloseSessionRequest request;
  request.set_name(Name(id));
  google::protobuf::Empty empty;
  if (absl::Status s = FromGrpc(stub.CloseSession(&context, request, &empty));
      !s.ok()) {
    return s;
  }
  std::printf("%s: closed\n", id.c_str());
  return absl::OkStatus();
}

// Exit status 0 when the server reports SERVING, for container health
// checks and scripts.
absl::Status Health(const std::shared_ptr<grpc::Channel>& channel) {
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(absl::Now() + absl::Seconds(5)));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service("diverlink.v1.DiverLink");
  grpc::health::v1::HealthCheckResponse response;
  if (absl::Status s = FromGrpc(stub->Check(&context, request, &response));
      !s.ok()) {
    return s;
  }
  const std::string status =
      grpc::health::v1::HealthCheckResponse::ServingStatus_Name(
          response.status());
  std::printf("%s\n", status.c_str());
  if (response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    return absl::UnavailableError(absl::StrCat("the server is ", status));
  }
  return absl::OkStatus();
}

absl::Status Run(const std::vector<char*>& args) {
  const std::string usage =
      "usage: diverlink-console [--server=ADDR] list | watch SESSION [--json] "
      "[--record=FILE] "
      "| reset SESSION | set-hold SESSION FRAMES | close SESSION | health";
  if (args.size() < 2) return absl::InvalidArgumentError(usage);
  const std::string command = args[1];
  client::ConnectionOptions connection;
  connection.address = absl::GetFlag(FLAGS_server);
  auto channel =
      client::OpenChannel(client::WithConnectionFlags(std::move(connection)));
  if (!channel.ok()) return channel.status();
  auto stub = v1::DiverLink::NewStub(*channel);
  if (command == "list" && args.size() == 2) return List(*stub);
  if (command == "health" && args.size() == 2) return Health(*channel);
  if (command == "watch" && args.size() == 3) return Watch(*stub, args[2]);
  if (command == "reset" && args.size() == 3) return Reset(*stub, args[2]);
  if (command == "close" && args.size() == 3) return Close(*stub, args[2]);
  if (command == "set-hold" && args.size() == 4) {
    return SetHold(*stub, args[2], args[3]);
  }
  return absl::InvalidArgumentError(usage);
}

}  // namespace
}  // namespace diverlink::console

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "The topside operator's view of diverlinkd's sessions: list, watch, "
      "reset, set-hold, close; health checks the server.");
  const std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  const absl::Status status = diverlink::console::Run(args);
  if (!status.ok()) {
    std::fprintf(stderr, "diverlink-console: %s\n", status.ToString().c_str());
    return 1;
  }
  return 0;
}
