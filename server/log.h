// SPDX-License-Identifier: Apache-2.0
//
// Minimal line logging to stderr (the journal, under systemd), as text,
// "2026-12-12T13:00:00.123Z I message", or as JSON for log collectors,
// {"time":"2026-12-12T13:00:00.123Z","level":"info","message":"..."}.
// One write per line, so lines from different threads do not interleave.

#ifndef DIVERLINK_SERVER_LOG_H_
#define DIVERLINK_SERVER_LOG_H_

#include <string>

#include "absl/strings/str_cat.h"

namespace diverlink::server {

enum class LogFormat { kText, kJson };

// For every later line, from any thread. Default: kText.
void SetLogFormat(LogFormat format);

// `level`: 'I', 'W' or 'E'.
void WriteLogLine(char level, const std::string& message);

}  // namespace diverlink::server

#define LOG_INFO(...) \
  ::diverlink::server::WriteLogLine('I', ::absl::StrCat(__VA_ARGS__))
#define LOG_WARNING(...) \
  ::diverlink::server::WriteLogLine('W', ::absl::StrCat(__VA_ARGS__))
#define LOG_ERROR(...) \
  ::diverlink::server::WriteLogLine('E', ::absl::StrCat(__VA_ARGS__))

#endif  // DIVERLINK_SERVER_LOG_H_
