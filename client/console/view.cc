// SPDX-License-Identifier: Apache-2.0

#include "client/console/view.h"

#include <algorithm>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/proto_time.h"

namespace diverlink::console {
namespace {

// At most this many instructions are kept for the screen.
constexpr size_t kInstructionsKept = 8;

std::string Clock(absl::Time t) {
  return absl::FormatTime("%H:%M:%S", t, absl::UTCTimeZone());
}

std::string Fit(std::string line, int width) {
  if (static_cast<int>(line.size()) > width) {
    line.resize(static_cast<size_t>(std::max(0, width - 1)));
    line += "~";
  }
  return line;
}

std::string Detector(const v1::PipelineConfig& p) {
  switch (p.diver_detector()) {
    case v1::DIVER_DETECTOR_MDPM:
      return "MDPM";
    case v1::DIVER_DETECTOR_CNN:
      return "CNN";
    case v1::DIVER_DETECTOR_NONE:
      return "none";
    default:
      return "default";
  }
}

std::string Hands(const v1::FrameResult& r) {
  if (r.hands().empty()) return "no hands";
  std::vector<std::string> parts;
  for (const v1::HandDetection& h : r.hands()) {
    parts.push_back(absl::StrFormat("%s %s %.2f",
                                    h.side() == v1::HAND_SIDE_LEFT ? "L" : "R",
                                    GestureName(h.gesture()), h.confidence()));
  }
  return absl::StrJoin(parts, ", ");
}

std::string Divers(const v1::FrameResult& r) {
  if (r.divers().empty()) return "no diver";
  const v1::DiverDetection& d = r.divers(0);
  const v1::BoundingBox& b = d.box();
  return absl::StrFormat(
      "track %u %s %.2f box %.0f,%.0f-%.0f,%.0f%s", d.track_id(),
      absl::AsciiStrToLower(v1::DetectionSource_Name(d.source()).substr(17)),
      d.confidence(), b.x_min(), b.y_min(), b.x_max(), b.y_max(),
      r.divers_size() > 1 ? absl::StrCat(" (+", r.divers_size() - 1, ")") : "");
}

}  // namespace

std::string GestureName(v1::Gesture gesture) {
  if (gesture == v1::GESTURE_UNSPECIFIED) return "-";
  return absl::AsciiStrToLower(v1::Gesture_Name(gesture).substr(8));
}

std::string TokenText(const v1::InstructionToken& t) {
  return t.value() >= 0 ? absl::StrCat(t.name(), " ", t.value()) : t.name();
}

std::string ProgressBar(uint32_t done, uint32_t total, int width) {
  const int cells = std::max(1, width);
  const int filled =
      total == 0
          ? 0
          : static_cast<int>(std::min<uint64_t>(done, total) * cells / total);
  return absl::StrCat("[", std::string(static_cast<size_t>(filled), '#'),
                      std::string(static_cast<size_t>(cells - filled), '.'),
                      "] ", done, "/", total);
}

void SessionView::OnSession(const v1::Session& session) {
  session_ = session;
  for (const v1::Instruction& in : session.recent_instructions()) {
    instructions_.push_back({FromProto(in.complete_time()), in.text()});
  }
  while (instructions_.size() > kInstructionsKept) instructions_.pop_front();
}

void SessionView::OnResult(const v1::FrameResult& result, uint32_t dropped) {
  last_ = result;
  ++results_;
  dropped_ += dropped + result.dropped_frames();
  if (result.status().code() != 0) {
    ++rejected_;
    last_error_ = absl::StrCat("frame ", result.sequence(), ": ",
                               result.status().message());
  }
  if (result.has_instruction()) {
    instructions_.push_back({FromProto(result.instruction().complete_time()),
                             result.instruction().text()});
    if (instructions_.size() > kInstructionsKept) instructions_.pop_front();
  }
}

std::vector<std::string> SessionView::Screen(int width, int height) const {
  const v1::DecoderState& d = last_.decoder();
  std::vector<std::string> top = {
      absl::StrFormat(
          "diverlink  %s  robot %s  %s  detector %s", session_.session_id(),
          session_.robot().robot_id(),
          absl::AsciiStrToLower(v1::Session::State_Name(session_.state())),
          Detector(session_.pipelines())),
      absl::StrFormat(
          "frame %d  results %d  server %.1f ms  dropped %d  "
          "rejected %d",
          last_.sequence(), results_,
          absl::ToDoubleMilliseconds(FromProto(last_.timings().total())),
          dropped_, rejected_),
      "",
      "diver    " + Divers(last_),
      "hands    " + Hands(last_),
      absl::StrCat("token    {", GestureName(last_.observed_token().left()),
                   ",", GestureName(last_.observed_token().right()), "}"),
      "",
      absl::StrCat("decoder  ", d.state(), "  ",
                   d.accepted_tokens().empty() ? "(nothing signed yet)" : ""),
  };
  if (!d.accepted_tokens().empty()) {
    std::vector<std::string> tokens;
    for (const v1::InstructionToken& t : d.accepted_tokens()) {
      tokens.push_back(TokenText(t));
    }
    top.back() += absl::StrJoin(tokens, " ");
  }
  top.push_back(
      d.has_held_token()
          ? absl::StrCat("holding  ", TokenText(d.held_token()),
                         d.held_token_valid() ? " " : " (ignored) ",
                         ProgressBar(d.held_frames(), d.hold_frames(), 20))
          : "holding  -");
  std::vector<std::string> bottom;
  if (!last_error_.empty()) bottom.push_back("error    " + last_error_);
  std::vector<std::string> said;
  for (const Said& s : instructions_) {
    said.push_back(absl::StrCat("  ", Clock(s.time), "  ", s.text));
  }
  // The header and decoder first; instructions take what room is left,
  // newest kept.
  const int room =
      std::max(0, height - static_cast<int>(top.size() + bottom.size()) - 2);
  std::vector<std::string> lines = top;
  lines.push_back("");
  lines.push_back(said.empty() ? "instructions: none yet" : "instructions:");
  const size_t first =
      said.size() > static_cast<size_t>(room) ? said.size() - room : 0;
  for (size_t i = first; i < said.size(); ++i) lines.push_back(said[i]);
  lines.insert(lines.end(), bottom.begin(), bottom.end());
  if (static_cast<int>(lines.size()) > height) {
    lines.resize(static_cast<size_t>(std::max(0, height)));
  }
  for (std::string& l : lines) l = Fit(std::move(l), width);
  return lines;
}

std::string SessionView::Line() const {
  const v1::DecoderState& d = last_.decoder();
  std::string line =
      absl::StrFormat("%s frame %d | %s | %s | {%s,%s} | %s",
                      session_.session_id(), last_.sequence(), Divers(last_),
                      Hands(last_), GestureName(last_.observed_token().left()),
                      GestureName(last_.observed_token().right()), d.state());
  if (d.has_held_token()) {
    absl::StrAppend(&line, " holding ", TokenText(d.held_token()), " ",
                    d.held_frames(), "/", d.hold_frames());
  }
  if (last_.status().code() != 0) {
    absl::StrAppend(&line, " | error: ", last_.status().message());
  }
  if (last_.has_instruction()) {
    absl::StrAppend(&line, " | INSTRUCTION ", last_.instruction().text());
  }
  return line;
}

}  // namespace diverlink::console
