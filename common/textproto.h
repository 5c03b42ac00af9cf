// SPDX-License-Identifier: Apache-2.0
//
// Reading protobuf text-format files (grammars, server config, scenarios)
// with errors that name the place: "source:line:column: message".
// Free functions, thread-safe.

#ifndef DIVERLINK_COMMON_TEXTPROTO_H_
#define DIVERLINK_COMMON_TEXTPROTO_H_

#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "google/protobuf/message.h"
#include "google/protobuf/text_format.h"

namespace diverlink {

// Parses `text` into `message`. `locations`, when not null, receives where
// each field was read, for errors found after parsing. INVALID_ARGUMENT
// "source:line:column: ..." (1-based) for a syntax or schema error.
absl::Status ParseTextProto(
    absl::string_view text, absl::string_view source,
    google::protobuf::Message& message,
    google::protobuf::TextFormat::ParseInfoTree* locations = nullptr);

// As ParseTextProto, but on top of what `message` holds: a field the text
// sets replaces the one there, a repeated field's entries are appended.
absl::Status MergeTextProto(absl::string_view text, absl::string_view source,
                            google::protobuf::Message& message);

// Reads `path` into `text`. NOT_FOUND naming the path when it cannot be read.
absl::Status ReadTextFile(const std::string& path, std::string& text);

// ReadTextFile, then ParseTextProto with the path as the source.
absl::Status ReadTextProtoFile(const std::string& path,
                               google::protobuf::Message& message);

}  // namespace diverlink

#endif  // DIVERLINK_COMMON_TEXTPROTO_H_
