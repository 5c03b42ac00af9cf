// SPDX-License-Identifier: Apache-2.0

#include "server/log.h"

#include <unistd.h>

#include <atomic>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/json.h"

namespace diverlink::server {
namespace {

std::atomic<LogFormat> log_format{LogFormat::kText};

const char* LevelName(char level) {
  switch (level) {
    case 'W':
      return "warning";
    case 'E':
      return "error";
    default:
      return "info";
  }
}

}  // namespace

void SetLogFormat(LogFormat format) { log_format.store(format); }

void WriteLogLine(char level, const std::string& message) {
  const std::string time = absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", absl::Now(),
                                            absl::UTCTimeZone());
  std::string line;
  if (log_format.load() == LogFormat::kJson) {
    line =
        absl::StrCat("{\"time\":\"", time, "\",\"level\":\"", LevelName(level),
                     "\",\"message\":", JsonString(message), "}\n");
  } else {
    line = absl::StrCat(time, " ", std::string(1, level), " ", message, "\n");
  }
  // A failed log write has nowhere to be reported.
  [[maybe_unused]] ssize_t written =
      ::write(STDERR_FILENO, line.data(), line.size());
}

}  // namespace diverlink::server
