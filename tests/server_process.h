// SPDX-License-Identifier: Apache-2.0
//
// Runs the real diverlinkd binary for integration tests and the bench's
// load and soak runs: on a free loopback port, with its stderr captured,
// stopped with SIGTERM (or killed).

#ifndef DIVERLINK_TESTS_SERVER_PROCESS_H_
#define DIVERLINK_TESTS_SERVER_PROCESS_H_

#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "grpcpp/grpcpp.h"

namespace diverlink::testing {

// Path of the diverlinkd built beside the tests.
std::string DiverlinkdPath();

// A fresh empty folder under $TEST_TMPDIR (default /tmp), removed with
// what it holds when the program exits.
std::string MakeTempDir();

class ServerProcess {
 public:
  // Starts diverlinkd with `args` plus --listen=127.0.0.1:0 (unless args
  // give --listen) and waits until it serves. The error carries its log.
  static absl::StatusOr<std::unique_ptr<ServerProcess>> Start(
      std::vector<std::string> args);
  // The same for another server-like program that takes --listen and
  // --port_file as diverlinkd does (the test tools' diverlink-impair).
  static absl::StatusOr<std::unique_ptr<ServerProcess>> StartProgram(
      const std::string& program, std::vector<std::string> args);

  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;
  ~ServerProcess();

  // "127.0.0.1:PORT".
  const std::string& address() const { return address_; }

  // Sends SIGTERM and waits up to `timeout`; returns the exit code, or -1
  // when it had to be killed.
  int Stop(absl::Duration timeout = absl::Seconds(15));
  // Sends SIGTERM and returns at once.
  void Terminate();
  // SIGKILL, as a crash or the kernel's OOM killer would; waits for it.
  void Kill();
  // Waits for exit; the exit code, or -1 after `timeout` (then killed).
  int Wait(absl::Duration timeout);

  // What the server wrote to stderr so far.
  std::string Log() const;

  // The process id; -1 once it has exited.
  pid_t pid() const { return pid_; }

 private:
  ServerProcess() = default;

  pid_t pid_ = -1;
  std::string address_;
  std::string log_path_;
};

// A fake of a gRPC service, served in this process on a free loopback
// port: for tests of a client against a server that misbehaves on purpose.
struct InProcessServer {
  std::unique_ptr<grpc::Server> server;  // Null when it cannot listen.
  std::string address;                   // "127.0.0.1:PORT".
};
InProcessServer ServeInProcess(grpc::Service& service);

struct ExitResult {
  int exit_code;  // -1 when it did not exit within the timeout.
  std::string log;
};

// Runs `program` with `args` until it exits; its stdout and stderr are the
// log. The exit code is -1 (after SIGKILL) when it outlives `timeout`.
ExitResult RunToExit(const std::string& program,
                     const std::vector<std::string>& args,
                     absl::Duration timeout);

// Runs diverlinkd with `args` until it exits (for start-up failures).
ExitResult RunDiverlinkdToExit(const std::vector<std::string>& args,
                               absl::Duration timeout);

}  // namespace diverlink::testing

#endif  // DIVERLINK_TESTS_SERVER_PROCESS_H_
