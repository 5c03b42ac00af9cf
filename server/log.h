// SPDX-License-Identifier: Apache-2.0
//
// Minimal line logging to stderr: "2026-12-12T13:00:00.123Z I message".
// One write per line, so lines from different threads do not interleave.

#ifndef DIVERLINK_SERVER_LOG_H_
#define DIVERLINK_SERVER_LOG_H_

#include <string>

#include "absl/strings/str_cat.h"

namespace diverlink::server {

void WriteLogLine(char level, const std::string& message);

}  // namespace diverlink::server

#define LOG_INFO(...) \
  ::diverlink::server::WriteLogLine('I', ::absl::StrCat(__VA_ARGS__))
#define LOG_WARNING(...) \
  ::diverlink::server::WriteLogLine('W', ::absl::StrCat(__VA_ARGS__))
#define LOG_ERROR(...) \
  ::diverlink::server::WriteLogLine('E', ::absl::StrCat(__VA_ARGS__))

#endif  // DIVERLINK_SERVER_LOG_H_
