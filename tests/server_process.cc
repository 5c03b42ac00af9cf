// SPDX-License-Identifier: Apache-2.0

#include "tests/server_process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/mutex.h"

namespace diverlink::testing {
namespace {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Forks and execs diverlinkd with stderr (and stdout) to `log_path`.
pid_t Spawn(const std::string& program, const std::vector<std::string>& args,
            const std::string& log_path) {
  std::vector<std::string> argv_storage = {program};
  argv_storage.insert(argv_storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, STDOUT_FILENO);
    dup2(fd, STDERR_FILENO);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

// Exit code of `pid`, or -1 (after SIGKILL) when it outlives `timeout`.
int WaitForExit(pid_t pid, absl::Duration timeout) {
  const absl::Time deadline = absl::Now() + timeout;
  int status = 0;
  while (absl::Now() < deadline) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid)
      return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    absl::SleepFor(absl::Milliseconds(10));
  }
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  return -1;
}

// The folders MakeTempDir made, removed when the program that made them
// exits: the suites run thousands of servers, and each left its folder in
// /tmp. A forked child that exits normally removes none of them.
class TempDirRegistry {
 public:
  ~TempDirRegistry() {
    if (getpid() != owner_) return;
    std::error_code ignored;
    for (const std::string& dir : dirs_)
      std::filesystem::remove_all(dir, ignored);
  }

  void Add(std::string dir) {
    MutexLock lock(&mutex_);
    dirs_.push_back(std::move(dir));
  }

 private:
  const pid_t owner_ = getpid();
  // The project's mutex: TSan cannot see Debian's absl::Mutex.
  Mutex mutex_;
  std::vector<std::string> dirs_;
};

TempDirRegistry& TempDirs() {
  static TempDirRegistry registry;
  return registry;
}

}  // namespace

std::string DiverlinkdPath() {
  return std::string(DIVERLINK_BINARY_DIR) + "/server/diverlinkd";
}

std::string MakeTempDir() {
  const char* base = std::getenv("TEST_TMPDIR");
  std::string pattern =
      absl::StrCat(base ? base : "/tmp", "/diverlink-test-XXXXXX");
  if (mkdtemp(pattern.data()) == nullptr) return std::string();
  TempDirs().Add(pattern);
  return pattern;
}

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::Start(
    std::vector<std::string> args) {
  return StartProgram(DiverlinkdPath(), std::move(args));
}

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::StartProgram(
    const std::string& program, std::vector<std::string> args) {
  const std::string dir = MakeTempDir();
  const std::string port_file = dir + "/port";
  bool has_listen = false;
  for (const std::string& a : args)
    has_listen |= absl::StartsWith(a, "--listen");
  if (!has_listen) args.push_back("--listen=127.0.0.1:0");
  args.push_back("--port_file=" + port_file);

  std::unique_ptr<ServerProcess> p(new ServerProcess());
  p->log_path_ = dir + "/diverlinkd.log";
  p->pid_ = Spawn(program, args, p->log_path_);
  const absl::Time deadline = absl::Now() + absl::Seconds(20);
  while (absl::Now() < deadline) {
    const std::string port = ReadFile(port_file);
    if (absl::EndsWith(port, "\n")) {
      p->address_ = absl::StrCat("127.0.0.1:", port.substr(0, port.size() - 1));
      return p;
    }
    int status;
    if (waitpid(p->pid_, &status, WNOHANG) == p->pid_) {
      p->pid_ = -1;
      return absl::InternalError(
          absl::StrCat(program, " exited at start: ", p->Log()));
    }
    absl::SleepFor(absl::Milliseconds(10));
  }
  return absl::DeadlineExceededError(
      absl::StrCat(program, " did not start: ", p->Log()));
}

ServerProcess::~ServerProcess() {
  if (pid_ > 0) Stop();
}

void ServerProcess::Terminate() {
  if (pid_ > 0) kill(pid_, SIGTERM);
}

void ServerProcess::Kill() {
  if (pid_ <= 0) return;
  kill(pid_, SIGKILL);
  Wait(absl::Seconds(10));
}

int ServerProcess::Wait(absl::Duration timeout) {
  if (pid_ <= 0) return -1;
  const int code = WaitForExit(pid_, timeout);
  pid_ = -1;
  return code;
}

int ServerProcess::Stop(absl::Duration timeout) {
  Terminate();
  return Wait(timeout);
}

std::string ServerProcess::Log() const { return ReadFile(log_path_); }

InProcessServer ServeInProcess(grpc::Service& service) {
  int port = 0;
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(),
                           &port);
  builder.RegisterService(&service);
  InProcessServer served;
  served.server = builder.BuildAndStart();
  served.address = absl::StrCat("127.0.0.1:", port);
  return served;
}

ExitResult RunToExit(const std::string& program,
                     const std::vector<std::string>& args,
                     absl::Duration timeout) {
  const std::string log_path = MakeTempDir() + "/program.log";
  const pid_t pid = Spawn(program, args, log_path);
  const int code = WaitForExit(pid, timeout);
  return {code, ReadFile(log_path)};
}

ExitResult RunDiverlinkdToExit(const std::vector<std::string>& args,
                               absl::Duration timeout) {
  return RunToExit(DiverlinkdPath(), args, timeout);
}

}  // namespace diverlink::testing
