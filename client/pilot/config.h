// SPDX-License-Identifier: Apache-2.0
//
// The pilot's settings: the defaults embedded from config/pilot.textproto,
// a user's file read on top (schema pilot_config.proto), checked before the
// robot moves. Free functions, thread-safe.

#ifndef DIVERLINK_CLIENT_PILOT_CONFIG_H_
#define DIVERLINK_CLIENT_PILOT_CONFIG_H_

#include <string>

#include "absl/status/statusor.h"
#include "client/pilot/pilot_config.pb.h"

namespace diverlink::pilot {

// The embedded defaults.
PilotConfig DefaultPilotConfig();

// The defaults with `text` (from `source`, for errors) on top: a field the
// text sets wins; a program or parameter table it gives replaces the
// default table whole. INVALID_ARGUMENT "source:line:column: ..." for a
// parse error; ValidatePilotConfig's errors otherwise.
absl::StatusOr<PilotConfig> PilotConfigFromText(const std::string& text,
                                                const std::string& source);
// The same for a file; NOT_FOUND naming it when it cannot be read.
absl::StatusOr<PilotConfig> LoadPilotConfig(const std::string& path);

// INVALID_ARGUMENT naming the field for what cannot work: no server
// address, a control rate outside (0, 1000] Hz, JPEG quality outside
// 1-100, an unknown camera source or link kind, reconnect waits that are
// not positive. The controller's own settings are checked by
// Controller::Create.
absl::Status ValidatePilotConfig(const PilotConfig& config);

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_CONFIG_H_
