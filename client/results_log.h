// SPDX-License-Identifier: Apache-2.0
//
// Frame results as JSON lines, one object per result:
//
//   {"recording":"file:dive.mp4","frame":36,"result":{...}}
//
// `recording` is the frame source as OpenFrameSource spells it, `frame` the
// frame's place in the recording from 0 (a skipped frame leaves a gap), and
// `result` the FrameResult in protobuf's JSON mapping with the proto's field
// names. The pilot's --results writes a live run this way and
// diverlink-batch a re-run, so the two can be joined on (recording, frame).

#ifndef DIVERLINK_CLIENT_RESULTS_LOG_H_
#define DIVERLINK_CLIENT_RESULTS_LOG_H_

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "diverlink/v1/diverlink.pb.h"

namespace diverlink::client {

// One line of a results file.
struct ResultRecord {
  std::string recording;
  int64_t frame = 0;
  v1::FrameResult result;
};

// The line for one result, without its newline.
std::string ResultLine(absl::string_view recording, int64_t frame,
                       const v1::FrameResult& result);
// A line back; INVALID_ARGUMENT saying what is wrong with it.
absl::StatusOr<ResultRecord> ParseResultLine(absl::string_view line);
// Every line of a results file; NOT_FOUND naming a file it cannot read,
// INVALID_ARGUMENT "path:line: ..." for a bad line.
absl::StatusOr<std::vector<ResultRecord>> ReadResults(const std::string& path);

// Writes a results file. Not thread-safe.
class ResultsLog {
 public:
  // Creates `path`, replacing what was there. UNAVAILABLE naming it when
  // it cannot be opened for writing.
  static absl::StatusOr<std::unique_ptr<ResultsLog>> Create(
      const std::string& path);
  ResultsLog(const ResultsLog&) = delete;
  ResultsLog& operator=(const ResultsLog&) = delete;
  ~ResultsLog();

  // Writes one line and flushes it, so that a run cut short keeps every
  // result it had. UNAVAILABLE naming the file when the write fails (a full
  // disk).
  absl::Status Write(absl::string_view recording, int64_t frame,
                     const v1::FrameResult& result);

  const std::string& path() const { return path_; }

 private:
  ResultsLog(std::FILE* file, std::string path)
      : file_(file), path_(std::move(path)) {}
  std::FILE* file_;
  std::string path_;
};

}  // namespace diverlink::client

#endif  // DIVERLINK_CLIENT_RESULTS_LOG_H_
