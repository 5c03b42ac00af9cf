// SPDX-License-Identifier: Apache-2.0

#include "server/log.h"

#include <unistd.h>

#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace diverlink::server {

void WriteLogLine(char level, const std::string& message) {
  std::string line = absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ ", absl::Now(),
                                      absl::UTCTimeZone());
  line += level;
  line += ' ';
  line += message;
  line += '\n';
  // A failed log write has nowhere to be reported.
  [[maybe_unused]] ssize_t written =
      ::write(STDERR_FILENO, line.data(), line.size());
}

}  // namespace diverlink::server
