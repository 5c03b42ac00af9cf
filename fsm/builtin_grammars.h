// SPDX-License-Identifier: Apache-2.0
//
// The grammars shipped in config/grammar/, compiled into the binary so that
// the server runs with no files beside it.

#ifndef DIVERLINK_FSM_BUILTIN_GRAMMARS_H_
#define DIVERLINK_FSM_BUILTIN_GRAMMARS_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "fsm/grammar.h"

namespace diverlink::fsm {

// Names of the built-in grammars ("default", "menu"), sorted.
std::vector<std::string> BuiltinGrammarNames();

// Parses the built-in grammar `name`. NOT_FOUND for an unknown name.
absl::StatusOr<std::shared_ptr<const Grammar>> LoadBuiltinGrammar(
    absl::string_view name);

}  // namespace diverlink::fsm

#endif  // DIVERLINK_FSM_BUILTIN_GRAMMARS_H_
