// SPDX-License-Identifier: Apache-2.0

#include "client/results_log.h"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "common/json.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"

namespace diverlink::client {

namespace pbu = google::protobuf::util;

std::string ResultLine(absl::string_view recording, int64_t frame,
                       const v1::FrameResult& result) {
  pbu::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  std::string json;
  // A FrameResult always converts (its strings come from the server's
  // protobuf parser, which checked them); an empty object would say not.
  (void)pbu::MessageToJsonString(result, &json, options);
  return absl::StrCat("{\"recording\":", JsonString(recording),
                      ",\"frame\":", frame,
                      ",\"result\":", json.empty() ? "{}" : json, "}");
}

absl::StatusOr<ResultRecord> ParseResultLine(absl::string_view line) {
  google::protobuf::Struct object;
  if (const pbu::Status s = pbu::JsonStringToMessage(
          google::protobuf::StringPiece(line.data(), line.size()), &object);
      !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("not a JSON object: ", s.message().as_string()));
  }
  const auto& fields = object.fields();
  ResultRecord record;
  const auto recording = fields.find("recording");
  if (recording == fields.end() || !recording->second.has_string_value()) {
    return absl::InvalidArgumentError("\"recording\": missing or not a string");
  }
  record.recording = recording->second.string_value();
  const auto frame = fields.find("frame");
  const double number =
      frame == fields.end() ? -1 : frame->second.number_value();
  if (frame == fields.end() || !frame->second.has_number_value() ||
      number < 0 || number != std::floor(number)) {
    return absl::InvalidArgumentError(
        "\"frame\": missing or not a whole number >= 0");
  }
  record.frame = static_cast<int64_t>(number);
  const auto result = fields.find("result");
  if (result == fields.end() || !result->second.has_struct_value()) {
    return absl::InvalidArgumentError("\"result\": missing or not an object");
  }
  std::string json;
  (void)pbu::MessageToJsonString(result->second.struct_value(), &json);
  // Fields a newer server added are no reason to refuse the rest.
  pbu::JsonParseOptions options;
  options.ignore_unknown_fields = true;
  if (const pbu::Status s =
          pbu::JsonStringToMessage(json, &record.result, options);
      !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "\"result\": not a FrameResult: ", s.message().as_string()));
  }
  return record;
}

absl::StatusOr<std::vector<ResultRecord>> ReadResults(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  std::vector<ResultRecord> records;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.empty()) continue;
    absl::StatusOr<ResultRecord> record = ParseResultLine(line);
    if (!record.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ":", number, ": ", record.status().message()));
    }
    records.push_back(std::move(*record));
  }
  return records;
}

absl::StatusOr<std::unique_ptr<ResultsLog>> ResultsLog::Create(
    const std::string& path) {
  std::FILE* file = std::fopen(path.c_str(), "w");
  if (file == nullptr) {
    return absl::UnavailableError(absl::StrCat(
        "cannot open ", path, " for writing: ", std::strerror(errno)));
  }
  return std::unique_ptr<ResultsLog>(new ResultsLog(file, path));
}

ResultsLog::~ResultsLog() { std::fclose(file_); }

absl::Status ResultsLog::Write(absl::string_view recording, int64_t frame,
                               const v1::FrameResult& result) {
  const std::string line =
      absl::StrCat(ResultLine(recording, frame, result), "\n");
  if (std::fwrite(line.data(), 1, line.size(), file_) != line.size() ||
      std::fflush(file_) != 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot write to ", path_, ": ", std::strerror(errno)));
  }
  return absl::OkStatus();
}

}  // namespace diverlink::client
