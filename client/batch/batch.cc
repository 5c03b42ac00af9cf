// SPDX-License-Identifier: Apache-2.0

#include "client/batch/batch.h"

#include <algorithm>
#include <chrono>
#include <deque>
#include <filesystem>
#include <memory>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"
#include "client/frame_source.h"
#include "client/pilot/pilot.h"
#include "client/pilot/session_link.h"
#include "client/session_stream.h"
#include "google/protobuf/empty.pb.h"

namespace diverlink::batch {
namespace {

namespace fs = std::filesystem;

// The API's limit on a session id.
constexpr size_t kMaxSessionId = 128;

absl::Status CloseSession(v1::DiverLink::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(10));
  // Behind a front proxy, the replica holding the session is the one that
  // can close it.
  client::RouteToSession(context, id);
  v1::CloseSessionRequest request;
  request.set_name("sessions/" + id);
  google::protobuf::Empty empty;
  return client::FromGrpc(stub.CloseSession(&context, request, &empty));
}

// A session of our own from its first frame. An id that resumes (a
// detached session left by an earlier run that did not get to close it)
// would carry that run's decoder and trackers into this one's results, so
// it is closed and opened afresh.
absl::StatusOr<std::unique_ptr<client::SessionStream>> OpenFreshSession(
    v1::DiverLink::Stub& stub, const v1::OpenSession& open) {
  for (int attempt = 0;; ++attempt) {
    auto stream = client::SessionStream::Open(stub, open);
    if (!stream.ok()) {
      return absl::Status(
          stream.status().code(),
          absl::StrCat("cannot open session \"", open.session_id(),
                       "\": ", stream.status().message()));
    }
    if (!(*stream)->opened().resumed()) return stream;
    (*stream)->Finish().IgnoreError();
    if (attempt > 0) {
      return absl::AlreadyExistsError(
          absl::StrCat("session \"", open.session_id(),
                       "\" keeps resuming an earlier session; choose another "
                       "--session_prefix"));
    }
    if (absl::Status s = CloseSession(stub, open.session_id()); !s.ok()) {
      return absl::Status(
          s.code(), absl::StrCat("session \"", open.session_id(),
                                 "\" is left from an earlier run and cannot "
                                 "be closed: ",
                                 s.message()));
    }
  }
}

// `status` with the frame's index in the recording before its message.
absl::Status AtFrame(int64_t index, const absl::Status& status) {
  return absl::Status(status.code(),
                      absl::StrCat("frame ", index, ": ", status.message()));
}

// A frame sent and not yet answered.
struct InFlight {
  uint64_t sequence;
  int64_t index;  // In the recording.
};

}  // namespace

absl::StatusOr<std::string> RecordingSource(const std::string& argument) {
  std::string path = argument;
  if (absl::StartsWith(argument, "file:") ||
      absl::StartsWith(argument, "dir:")) {
    path = argument.substr(argument.find(':') + 1);
  } else if (absl::StartsWith(argument, "device:") ||
             absl::StartsWith(argument, "sim:")) {
    return absl::InvalidArgumentError(
        absl::StrCat(argument,
                     ": not a recording; diverlink-batch reads video "
                     "files and image folders"));
  }
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (fs::is_directory(status)) return absl::StrCat("dir:", path);
  if (fs::is_regular_file(status)) return absl::StrCat("file:", path);
  if (!fs::exists(status)) {
    return absl::NotFoundError(absl::StrCat("no such file or folder: ", path));
  }
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": neither a video file nor a folder of images"));
}

std::string SessionIdFor(absl::string_view prefix, absl::string_view source,
                         int n) {
  // The last path component of "file:PATH" or "dir:PATH" (a folder's
  // trailing slash ignored).
  absl::string_view path = source.substr(source.find(':') + 1);
  while (path.size() > 1 && path.back() == '/') path.remove_suffix(1);
  const size_t slash = path.rfind('/');
  if (slash != absl::string_view::npos && path.size() > 1) {
    path.remove_prefix(slash + 1);
  }
  std::string name;
  for (char c : path) {
    const bool allowed = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') ||
                         (c >= '0' && c <= '9') || c == '.' || c == '_' ||
                         c == '-';
    name += allowed ? c : '_';
  }
  const std::string suffix = absl::StrCat("-", n);
  std::string id = absl::StrCat(prefix, "-", name);
  // Cut the name, never the number that keeps two recordings apart.
  id.resize(std::min(id.size(), kMaxSessionId - suffix.size()));
  return id + suffix;
}

absl::Status Reprocess(v1::DiverLink::Stub& stub,
                       const pilot::PilotConfig& config,
                       const std::string& source,
                       const ReprocessOptions& options,
                       client::ResultsLog& results, RecordingSummary& summary) {
  auto frames = client::OpenFrameSource(source, config.camera().fps(),
                                        client::Pacing::kAsFastAsRead);
  if (!frames.ok()) return frames.status();
  v1::OpenSession open = pilot::OpenRequestFor(config);
  open.set_session_id(options.session_id);
  open.mutable_robot()->mutable_camera()->set_camera_id(source);
  auto stream = OpenFreshSession(stub, open);
  if (!stream.ok()) return stream.status();
  if (options.on_start) options.on_start((*frames)->frame_count());

  const size_t window = static_cast<size_t>(std::max(options.window, 1));
  std::deque<InFlight> in_flight;
  std::vector<unsigned char> scratch;
  v1::Frame frame;
  v1::FrameResult result;
  uint64_t sequence = 0;
  bool more = true;
  bool broken = false;    // The stream failed; Finish says why.
  int64_t broken_at = 0;  // The frame it failed on.
  absl::Status failure;
  while (failure.ok() && !broken) {
    // Keep the window full: with more than one, the server works on a
    // frame while the next waits in its queue and this thread encodes.
    while (more && in_flight.size() < window) {
      absl::StatusOr<client::CapturedFrame> captured = (*frames)->Next();
      if (absl::IsOutOfRange(captured.status())) {
        more = false;
      } else if (absl::IsDataLoss(captured.status())) {
        ++summary.unreadable;
        if (options.on_warning) {
          options.on_warning(std::string(captured.status().message()));
        }
      } else if (!captured.ok()) {
        failure = captured.status();
        more = false;
      } else {
        pilot::EncodeFrame(captured->bgr, config.camera(), ++sequence,
                           captured->time, scratch, frame);
        if (!(*stream)->Write(frame)) {
          broken = true;
          broken_at = captured->index;
          break;
        }
        ++summary.frames;
        in_flight.push_back({sequence, captured->index});
      }
    }
    if (broken || !failure.ok() || in_flight.empty()) break;
    if (!(*stream)->Read(result)) {
      broken = true;
      broken_at = in_flight.front().index;
      break;
    }
    // Results come in frame order; frames the server dropped have none.
    while (!in_flight.empty() &&
           in_flight.front().sequence < result.sequence()) {
      in_flight.pop_front();
    }
    if (in_flight.empty() || in_flight.front().sequence != result.sequence()) {
      failure = absl::InternalError(
          absl::StrCat("the server answered frame sequence ", result.sequence(),
                       ", which was not sent"));
      break;
    }
    const int64_t index = in_flight.front().index;
    in_flight.pop_front();
    if (absl::Status s = results.Write(source, index, result); !s.ok()) {
      failure = AtFrame(index, s);
      break;
    }
    ++summary.results;
    summary.with_diver += result.divers_size() > 0;
    if (result.has_instruction()) {
      summary.instructions.push_back(result.instruction().text());
    }
    if (options.on_progress) options.on_progress(index + 1);
    if (result.dropped_frames() > 0) {
      failure = AtFrame(
          index,
          absl::FailedPreconditionError(absl::StrCat(
              "the server dropped ", result.dropped_frames(),
              " frame(s) unprocessed before this one: --window=",
              options.window,
              " frames in flight are more than it queues; lower --window, or "
              "raise the server's frame_queue_size to at least --window")));
    } else if (result.status().code() != 0) {
      failure = AtFrame(
          index,
          absl::Status(static_cast<absl::StatusCode>(result.status().code()),
                       absl::StrCat("the server rejected the frame: ",
                                    result.status().message())));
    }
  }
  if (broken) {
    const absl::Status why = (*stream)->Finish();
    failure = AtFrame(
        broken_at,
        absl::Status(
            why.ok() ? absl::StatusCode::kUnavailable : why.code(),
            absl::StrCat("the stream broke: ",
                         why.ok() ? "the server ended it" : why.message())));
  } else {
    // Nothing more is wanted from a failed stream.
    if (!failure.ok()) (*stream)->Cancel();
    const absl::Status finished = (*stream)->Finish();
    if (failure.ok() && !finished.ok()) failure = finished;
  }
  if (failure.ok() && summary.frames == 0) {
    failure = absl::NotFoundError(absl::StrCat(
        "no frame of ", source.substr(source.find(':') + 1), " could be read"));
  }
  if (failure.ok() && options.on_progress) {
    // The whole recording, unreadable images included.
    options.on_progress(summary.frames + summary.unreadable);
  }
  // Freed now rather than kept for a robot that will not come back.
  const absl::Status closed = CloseSession(stub, options.session_id);
  if (!failure.ok()) return failure;
  if (!closed.ok()) {
    return absl::Status(
        closed.code(),
        absl::StrCat("every frame was processed, but session \"",
                     options.session_id,
                     "\" could not be closed: ", closed.message()));
  }
  return absl::OkStatus();
}

std::string SummaryText(const RecordingSummary& s) {
  std::string text = absl::StrCat(
      s.frames, " frames, ", s.results, " results, diver in ", s.with_diver,
      ", instructions [", absl::StrJoin(s.instructions, ", "), "]");
  if (s.unreadable > 0) {
    absl::StrAppend(&text, ", ", s.unreadable, " unreadable image(s) skipped");
  }
  return text;
}

}  // namespace diverlink::batch
