// SPDX-License-Identifier: Apache-2.0
//
// diverlink-script: streams the built-in scripted session (a diver signing
// the six test instructions of gestures.md) through a diverlinkd and prints
// what comes back. Exits 0 when every instruction decoded as expected.
//
//   diverlink-script [--server=127.0.0.1:50051] [--session_id=ID]

#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"
#include "client/connection_flags.h"
#include "client/scripted_session.h"
#include "client/session_stream.h"

ABSL_FLAG(std::string, server, "127.0.0.1:50051",
          "diverlinkd address (host:port or unix:/path).");
ABSL_FLAG(std::string, session_id, "",
          "Session id; empty lets the server pick one.");
ABSL_FLAG(absl::Duration, timeout, absl::Seconds(60),
          "Give up after this long.");

namespace diverlink::client {
namespace {

std::string TokenText(const v1::InstructionToken& t) {
  return t.value() >= 0 ? absl::StrCat(t.name(), " ", t.value()) : t.name();
}

std::string ClauseText(const v1::Clause& c) {
  std::string out = c.task().empty() ? "menu" : c.task();
  if (c.argument_case() == v1::Clause::kProgram)
    absl::StrAppend(&out, " program ", c.program());
  if (c.argument_case() == v1::Clause::kParameter) {
    absl::StrAppend(&out, " parameter ", c.parameter());
  }
  if (!c.action().empty()) absl::StrAppend(&out, " ", c.action());
  if (c.has_duration())
    absl::StrAppend(&out, " for ", c.duration().seconds(), "s");
  return out;
}

int Run() {
  client::ConnectionOptions connection;
  connection.address = absl::GetFlag(FLAGS_server);
  auto channel =
      client::OpenChannel(client::WithConnectionFlags(std::move(connection)));
  if (!channel.ok()) {
    std::fprintf(stderr, "diverlink-script: %s\n",
                 channel.status().ToString().c_str());
    return 2;
  }
  auto stub = v1::DiverLink::NewStub(*channel);
  v1::OpenSession open;
  open.set_session_id(absl::GetFlag(FLAGS_session_id));
  open.mutable_robot()->set_robot_id("scripted-diver");
  auto stream = SessionStream::Open(*stub, open, absl::GetFlag(FLAGS_timeout));
  if (!stream.ok()) {
    std::fprintf(stderr, "diverlink-script: cannot open a session at %s: %s\n",
                 absl::GetFlag(FLAGS_server).c_str(),
                 stream.status().ToString().c_str());
    return 1;
  }
  const v1::Session& session = (*stream)->opened().session();
  std::printf(
      "session %s opened: grammar \"%s\", a token is accepted after %u "
      "frames\n",
      session.session_id().c_str(),
      session.decoder_config().grammar_name().c_str(),
      session.decoder_config().hold_frames());

  const std::vector<ScriptedInstruction> script = SixTestInstructions();
  ScriptOptions options;
  options.hold_frames =
      static_cast<int>(session.decoder_config().hold_frames());
  options.start = absl::Now();
  std::vector<std::string> decoded;
  absl::Duration round_trips;
  const std::vector<v1::Frame> frames = ScriptFrames(script, options);
  for (const v1::Frame& frame : frames) {
    const absl::Time sent = absl::Now();
    auto result = (*stream)->Send(frame);
    round_trips += absl::Now() - sent;
    if (!result.ok()) {
      std::fprintf(stderr, "diverlink-script: stream failed at frame %lu: %s\n",
                   static_cast<unsigned long>(frame.sequence()),
                   result.status().ToString().c_str());
      return 1;
    }
    for (const v1::DecoderEvent& e : result->events()) {
      if (e.kind() == v1::DecoderEvent::TOKEN_ACCEPTED) {
        std::vector<std::string> so_far;
        for (const auto& t : result->decoder().accepted_tokens())
          so_far.push_back(TokenText(t));
        std::printf("frame %4lu  accepted %-9s state %-13s [%s]\n",
                    static_cast<unsigned long>(result->sequence()),
                    TokenText(e.token()).c_str(),
                    result->decoder().state().c_str(),
                    absl::StrJoin(so_far, " ").c_str());
      } else if (e.kind() == v1::DecoderEvent::TOKEN_IGNORED) {
        std::printf("frame %4lu  ignored  %s (no transition)\n",
                    static_cast<unsigned long>(result->sequence()),
                    TokenText(e.token()).c_str());
      } else if (e.kind() == v1::DecoderEvent::INSTRUCTION_ABANDONED) {
        std::printf("frame %4lu  abandoned \"%s\"\n",
                    static_cast<unsigned long>(result->sequence()),
                    e.partial_text().c_str());
      }
    }
    if (result->has_instruction()) {
      const v1::Instruction& in = result->instruction();
      std::vector<std::string> clauses;
      for (const v1::Clause& c : in.clauses()) clauses.push_back(ClauseText(c));
      std::printf("frame %4lu  INSTRUCTION #%lu  %-28s kind %s: %s\n",
                  static_cast<unsigned long>(result->sequence()),
                  static_cast<unsigned long>(in.instruction_id()),
                  in.text().c_str(), in.kind().c_str(),
                  absl::StrJoin(clauses, ", then ").c_str());
      decoded.push_back(in.text());
    }
  }
  if (absl::Status s = (*stream)->Finish(); !s.ok()) {
    std::fprintf(stderr, "diverlink-script: stream ended with %s\n",
                 s.ToString().c_str());
  }

  int matched = 0;
  for (size_t i = 0; i < script.size(); ++i) {
    const bool ok = i < decoded.size() && decoded[i] == script[i].expected_text;
    matched += ok ? 1 : 0;
    if (!ok) {
      std::printf("MISMATCH: \"%s\" should decode to \"%s\"\n",
                  script[i].description.c_str(),
                  script[i].expected_text.c_str());
    }
  }
  const bool all = matched == static_cast<int>(script.size()) &&
                   decoded.size() == script.size();
  std::printf(
      "summary: %d/%zu instructions as expected (%zu emitted), %zu frames, "
      "mean round trip %.3f ms\n",
      matched, script.size(), decoded.size(), frames.size(),
      absl::ToDoubleMilliseconds(round_trips) /
          static_cast<double>(frames.size()));
  return all ? 0 : 1;
}

}  // namespace
}  // namespace diverlink::client

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Streams the built-in scripted session (the six test instructions) "
      "through diverlinkd.");
  absl::ParseCommandLine(argc, argv);
  return diverlink::client::Run();
}
