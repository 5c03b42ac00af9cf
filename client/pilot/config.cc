// SPDX-License-Identifier: Apache-2.0

#include "client/pilot/config.h"

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/textproto.h"

namespace diverlink::pilot {

extern const char kDefaultPilotConfigText[];

namespace {

bool Positive(const google::protobuf::Duration& d) {
  return d.seconds() > 0 || (d.seconds() == 0 && d.nanos() > 0);
}

}  // namespace

PilotConfig DefaultPilotConfig() {
  PilotConfig config;
  // The build checks the embedded file parses (pilot_config_test).
  ParseTextProto(kDefaultPilotConfigText, "config/pilot.textproto", config)
      .IgnoreError();
  return config;
}

absl::StatusOr<PilotConfig> PilotConfigFromText(const std::string& text,
                                                const std::string& source) {
  // Parsed alone first, to see which tables it replaces.
  PilotConfig own;
  if (absl::Status s = ParseTextProto(text, source, own); !s.ok()) return s;
  PilotConfig config = DefaultPilotConfig();
  if (own.program_size() > 0) config.clear_program();
  if (own.parameter_size() > 0) config.clear_parameter();
  if (absl::Status s = MergeTextProto(text, source, config); !s.ok()) return s;
  if (absl::Status s = ValidatePilotConfig(config); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", s.message()));
  }
  return config;
}

absl::StatusOr<PilotConfig> LoadPilotConfig(const std::string& path) {
  std::string text;
  if (absl::Status s = ReadTextFile(path, text); !s.ok()) return s;
  return PilotConfigFromText(text, path);
}

absl::Status ValidatePilotConfig(const PilotConfig& c) {
  if (c.server().address().empty()) {
    return absl::InvalidArgumentError("server.address is empty");
  }
  if (!Positive(c.server().reconnect_initial()) ||
      !Positive(c.server().reconnect_max()) ||
      !Positive(c.server().result_timeout())) {
    return absl::InvalidArgumentError(
        "server.reconnect_initial, server.reconnect_max and "
        "server.result_timeout must be positive");
  }
  if (!(c.control_rate_hz() > 0 && c.control_rate_hz() <= 1000)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "control_rate_hz must be in (0, 1000], got ", c.control_rate_hz()));
  }
  const CameraConfig& cam = c.camera();
  if (cam.jpeg_quality() < 1 || cam.jpeg_quality() > 100) {
    return absl::InvalidArgumentError(absl::StrCat(
        "camera.jpeg_quality must be 1-100, got ", cam.jpeg_quality()));
  }
  if (!(cam.fps() > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("camera.fps must be positive, got ", cam.fps()));
  }
  if ((cam.width() == 0) != (cam.height() == 0)) {
    return absl::InvalidArgumentError(
        "camera.width and camera.height are set together or not at all");
  }
  bool known_source = false;
  for (const char* prefix : {"device:", "file:", "dir:", "sim:"}) {
    known_source = known_source || absl::StartsWith(cam.source(), prefix);
  }
  if (!known_source) {
    return absl::InvalidArgumentError(absl::StrCat(
        "camera.source \"", cam.source(),
        "\": expected device:N, file:PATH, dir:PATH or sim:SCENARIO"));
  }
  const std::string& target = c.link().target();
  if (target != "sim" && target != "none" &&
      !absl::StartsWith(target, "udp:") && !absl::StartsWith(target, "ros:")) {
    return absl::InvalidArgumentError(
        absl::StrCat("link.target \"", target,
                     "\": expected sim, none, udp:HOST:PORT or ros:TOPIC"));
  }
  if (target == "sim" && !absl::StartsWith(cam.source(), "sim:")) {
    return absl::InvalidArgumentError(
        "link.target \"sim\" needs a sim: camera (the simulated Aqua moves "
        "the sim's camera)");
  }
  return absl::OkStatus();
}

}  // namespace diverlink::pilot
