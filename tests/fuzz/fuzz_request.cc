// SPDX-License-Identifier: Apache-2.0
//
// libFuzzer target: the whole request handler fed arbitrary bytes as
// serialized requests, as a stream would bring them. The input is a series
// of records (a two-byte little-endian length, then that many bytes of a
// serialized StreamSessionRequest). The first must parse as an `open`,
// which goes through Session::Create as the server's StreamSession does;
// each later one that parses as a frame goes through ProcessFrame. The
// session runs without models (divers and hands come from MDPM or client
// tokens), so that each input is quick. Every frame must get a result for
// its own sequence, and a rejected frame must carry a message.

#include <cstdint>
#include <cstdlib>
#include <map>
#include <memory>

#include "absl/time/clock.h"
#include "diverlink/v1/diverlink.pb.h"
#include "fsm/builtin_grammars.h"
#include "server/session.h"

namespace {

const diverlink::server::SessionDefaults& Defaults() {
  static const auto* defaults = [] {
    auto* d = new diverlink::server::SessionDefaults();
    d->grammars["default"] = *diverlink::fsm::LoadBuiltinGrammar("default");
    d->grammars["menu"] = *diverlink::fsm::LoadBuiltinGrammar("menu");
    d->max_frame_bytes = 1 << 16;
    d->image_limits.max_width = 256;
    d->image_limits.max_height = 256;
    return d;
  }();
  return *defaults;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::shared_ptr<diverlink::server::Session> session;
  diverlink::v1::StreamSessionRequest request;
  diverlink::v1::FrameResult result;
  const absl::Time start = absl::FromUnixSeconds(1'800'000'000);
  int frames = 0;
  size_t at = 0;
  while (at + 2 <= size) {
    const size_t length = data[at] | (data[at + 1] << 8);
    at += 2;
    if (length > size - at) break;
    if (!request.ParseFromArray(data + at, static_cast<int>(length))) break;
    at += length;
    if (session == nullptr) {
      if (!request.has_open()) break;  // The server ends such a stream.
      auto created = diverlink::server::Session::Create("fuzz", request.open(),
                                                        Defaults(), start);
      if (!created.ok()) {
        if (created.status().message().empty()) std::abort();
        break;
      }
      session = *std::move(created);
      continue;
    }
    if (!request.has_frame()) continue;  // Answered with an error, no state.
    session->ProcessFrame(
        request.frame(), start + absl::Milliseconds(100 * ++frames), 0, result);
    if (result.sequence() != request.frame().sequence()) std::abort();
    if (result.status().code() != 0 && result.status().message().empty())
      std::abort();
  }
  return 0;
}
