// SPDX-License-Identifier: Apache-2.0

#include "common/textproto.h"

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "google/protobuf/io/tokenizer.h"

namespace diverlink {
namespace {

// Keeps the first error with its 1-based position.
class FirstErrorCollector : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int line, google::protobuf::io::ColumnNumber column,
                const std::string& message) override {
    if (error_.empty()) {
      error_ = absl::StrCat(line + 1, ":", column + 1, ": ", message);
    }
  }
  const std::string& error() const { return error_; }

 private:
  std::string error_;
};

absl::Status Read(absl::string_view text, absl::string_view source,
                  google::protobuf::Message& message, bool merge,
                  google::protobuf::TextFormat::ParseInfoTree* locations) {
  FirstErrorCollector errors;
  google::protobuf::TextFormat::Parser parser;
  parser.RecordErrorsTo(&errors);
  if (locations) parser.WriteLocationsTo(locations);
  const std::string input(text);
  const bool ok = merge ? parser.MergeFromString(input, &message)
                        : parser.ParseFromString(input, &message);
  if (!ok) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ":", errors.error()));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ParseTextProto(
    absl::string_view text, absl::string_view source,
    google::protobuf::Message& message,
    google::protobuf::TextFormat::ParseInfoTree* locations) {
  return Read(text, source, message, /*merge=*/false, locations);
}

absl::Status MergeTextProto(absl::string_view text, absl::string_view source,
                            google::protobuf::Message& message) {
  return Read(text, source, message, /*merge=*/true, nullptr);
}

absl::Status ReadTextFile(const std::string& path, std::string& text) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  std::ostringstream s;
  s << in.rdbuf();
  text = s.str();
  return absl::OkStatus();
}

absl::Status ReadTextProtoFile(const std::string& path,
                               google::protobuf::Message& message) {
  std::string text;
  if (absl::Status s = ReadTextFile(path, text); !s.ok()) return s;
  return ParseTextProto(text, path, message);
}

}  // namespace diverlink
