// SPDX-License-Identifier: Apache-2.0

#include "client/pilot/pilot.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"
#include "common/clock.h"
#include "common/json.h"
#include "common/proto_time.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace diverlink::pilot {
namespace {

std::string TimeText(absl::Time t) {
  return absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", t, absl::UTCTimeZone());
}

}  // namespace

void EncodeFrame(const cv::Mat& image, const CameraConfig& camera,
                 uint64_t sequence, absl::Time capture_time,
                 std::vector<unsigned char>& scratch, v1::Frame& frame) {
  thread_local cv::Mat resized;
  const cv::Mat* src = &image;
  if (camera.width() > 0 && (image.cols != static_cast<int>(camera.width()) ||
                             image.rows != static_cast<int>(camera.height()))) {
    cv::resize(image, resized,
               cv::Size(static_cast<int>(camera.width()),
                        static_cast<int>(camera.height())),
               0, 0, cv::INTER_AREA);
    src = &resized;
  }
  cv::imencode(
      ".jpg", *src, scratch,
      {cv::IMWRITE_JPEG_QUALITY, static_cast<int>(camera.jpeg_quality())});
  frame.Clear();
  frame.set_sequence(sequence);
  ToProto(capture_time, *frame.mutable_capture_time());
  v1::Image* img = frame.mutable_image();
  img->set_encoding(v1::Image::JPEG);
  img->set_data(scratch.data(), scratch.size());
}

absl::StatusOr<std::unique_ptr<PilotLog>> PilotLog::Open(
    const std::string& path, bool quiet) {
  std::FILE* file = nullptr;
  if (!path.empty()) {
    file = std::fopen(path.c_str(), "a");
    if (file == nullptr) {
      return absl::UnavailableError(
          absl::StrCat("cannot open the log ", path, " for appending"));
    }
  }
  return std::unique_ptr<PilotLog>(new PilotLog(file, quiet));
}

PilotLog::~PilotLog() {
  if (file_ != nullptr) std::fclose(file_);
}

void PilotLog::Event(absl::Time time, const std::string& kind,
                     const std::string& fields) {
  const std::string line = absl::StrCat(
      "{\"time\":\"", TimeText(time), "\",\"event\":", JsonString(kind),
      fields.empty() ? "" : ",", fields, "}\n");
  MutexLock lock(&mu_);
  if (!quiet_) std::fputs(line.c_str(), stderr);
  if (file_ != nullptr) {
    std::fputs(line.c_str(), file_);
    std::fflush(file_);
  }
}

void PilotLog::Failure(absl::Time time, const std::string& kind,
                       const absl::Status& error) {
  Event(time, kind, absl::StrCat("\"error\":", JsonString(error.message())));
}

void PilotLog::OnInstruction(absl::Time time, const v1::Instruction& in,
                             const absl::Status& outcome) {
  Event(time, outcome.ok() ? "instruction" : "instruction_refused",
        absl::StrCat(
            "\"id\":", in.instruction_id(), ",\"text\":", JsonString(in.text()),
            outcome.ok()
                ? ""
                : absl::StrCat(",\"error\":", JsonString(outcome.message()))));
}

void PilotLog::OnActivity(absl::Time time, const Activity& a) {
  Event(time, "activity",
        absl::StrCat("\"task\":", JsonString(Task_Name(a.task)),
                     ",\"snapshots\":", a.snapshots ? "true" : "false",
                     ",\"instruction\":", a.instruction_id,
                     ",\"what\":", JsonString(a.description)));
}

void PilotLog::OnParameter(absl::Time time, int number,
                           const std::string& setting, double value) {
  Event(time, "parameter",
        absl::StrCat("\"number\":", number, ",\"setting\":",
                     JsonString(setting), ",\"value\":", value));
}

bool Snapshotter::Offer(const Activity& activity, double interval_s,
                        absl::Time time, uint64_t sequence,
                        const std::string& jpeg) {
  if (!activity.snapshots || time - last_ < absl::Seconds(interval_s)) {
    return false;
  }
  std::error_code ec;
  std::filesystem::create_directories(directory_, ec);
  // Named by the capture time too: the sequence starts at 1 again in every
  // run, and a restarted pilot overwrote the earlier dive's pictures.
  const std::string path = absl::StrCat(
      directory_, "/frame-",
      absl::FormatTime("%Y%m%dT%H%M%E3SZ", time, absl::UTCTimeZone()), "-",
      sequence, ".jpg");
  std::ofstream out(path, std::ios::binary);
  out.write(jpeg.data(), static_cast<std::streamsize>(jpeg.size()));
  if (!out) {
    if (log_) {
      log_->Event(time, "snapshot_failed",
                  absl::StrCat("\"path\":", JsonString(path)));
    }
    return false;
  }
  last_ = time;
  ++saved_;
  return true;
}

absl::StatusOr<LiveSummary> RunLive(
    const PilotConfig& config, client::FrameSource& source,
    SessionLink& session, Controller& controller, Mutex& mu, AquaLink& link,
    PilotLog& log, client::ResultsLog* results, const std::atomic<bool>& stop) {
  std::atomic<bool> done{false};
  const absl::Duration period = absl::Seconds(1.0 / config.control_rate_hz());

  std::thread control([&] {
    absl::Time next = MonotonicNow();
    // Link failures are logged once per outage, not at 20 Hz. An outage
    // ends after a second of good sends: a UDP bridge that is not
    // listening fails every other send (the kernel reports the refusal on
    // the send after it), and each of those must not count as a new one.
    const int good_sends_to_recover =
        std::max(1, static_cast<int>(config.control_rate_hz()));
    int failed_sends = 0;  // In this outage; 0: none.
    int good_sends = 0;    // Since the outage's last failure.
    while (!done.load()) {
      AquaCommand command;
      {
        MutexLock lock(&mu);
        command = controller.Tick(MonotonicNow());
      }
      if (absl::Status s = link.Send(command); !s.ok()) {
        if (failed_sends++ == 0) log.Failure(MonotonicNow(), "link_error", s);
        good_sends = 0;
      } else if (failed_sends > 0 && ++good_sends >= good_sends_to_recover) {
        log.Event(MonotonicNow(), "link_recovered",
                  absl::StrCat("\"failed_sends\":", failed_sends));
        failed_sends = 0;
      }
      next += period;
      const absl::Time now = MonotonicNow();
      if (next < now) next = now;  // Late: do not burst to catch up.
      absl::SleepFor(next - now);
    }
    // Leave the robot hovering.
    AquaCommand hover;
    {
      MutexLock lock(&mu);
      hover = controller.Stop(MonotonicNow());
    }
    link.Send(hover).IgnoreError();
  });

  Snapshotter snapshots(config.snapshots().directory(), &log);
  std::vector<unsigned char> scratch;
  v1::Frame frame;
  uint64_t sequence = 0;
  absl::Status outcome;
  LiveSummary summary;
  absl::Duration server_time;
  bool results_ok = true;
  while (!stop.load()) {
    absl::StatusOr<client::CapturedFrame> captured = source.Next();
    if (absl::IsOutOfRange(captured.status())) break;
    if (absl::IsDataLoss(captured.status())) {
      log.Failure(MonotonicNow(), "frame_skipped", captured.status());
      continue;
    }
    if (!captured.ok()) {
      outcome = captured.status();
      break;
    }
    EncodeFrame(captured->bgr, config.camera(), ++sequence, captured->time,
                scratch, frame);
    ++summary.frames;
    absl::StatusOr<v1::FrameResult> result = session.Send(frame);
    if (!result.ok()) continue;  // The link reports drops; the watchdog hovers.
    ++summary.results;
    if (results != nullptr && results_ok) {
      if (absl::Status s = results->Write(config.camera().source(),
                                          captured->index, *result);
          !s.ok()) {
        // The robot flies on; the file is what failed. Said once.
        log.Failure(MonotonicNow(), "results_error", s);
        results_ok = false;
      }
    }
    summary.with_diver += result->divers_size() > 0;
    server_time += FromProto(result->timings().total());
    if (result->has_instruction())
      summary.instructions.push_back(result->instruction().text());
    Activity activity;
    double interval;
    {
      MutexLock lock(&mu);
      controller.OnResult(*result, MonotonicNow());
      activity = controller.activity();
      interval = controller.parameters().Get("snapshot_interval_s");
    }
    snapshots.Offer(activity, interval, captured->time, sequence,
                    frame.image().data());
  }
  done.store(true);
  control.join();
  session.Close().IgnoreError();
  if (!outcome.ok()) return outcome;
  summary.camera_skipped = source.skipped();
  if (summary.results > 0) {
    summary.mean_server_ms =
        absl::ToDoubleMilliseconds(server_time) / summary.results;
  }
  return summary;
}

std::string LiveSummaryText(const LiveSummary& s) {
  return absl::StrFormat(
      "%d frames streamed (%lld skipped while behind), %d results, diver "
      "seen in %d; server %.1f ms/frame; instructions [%s]",
      s.frames, static_cast<long long>(s.camera_skipped), s.results,
      s.with_diver, s.mean_server_ms, absl::StrJoin(s.instructions, ", "));
}

}  // namespace diverlink::pilot
