// SPDX-License-Identifier: Apache-2.0
//
// JSON text for the hand-written JSON lines of logs (the protobuf JSON
// printer covers messages).

#ifndef DIVERLINK_COMMON_JSON_H_
#define DIVERLINK_COMMON_JSON_H_

#include <string>

#include "absl/strings/string_view.h"

namespace diverlink {

// `text` as a JSON string literal, quotes included; control characters are
// escaped, other bytes pass through (UTF-8 stays UTF-8).
std::string JsonString(absl::string_view text);

}  // namespace diverlink

#endif  // DIVERLINK_COMMON_JSON_H_
