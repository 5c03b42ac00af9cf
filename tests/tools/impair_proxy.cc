// SPDX-License-Identifier: Apache-2.0
//
// diverlink-impair: a TCP proxy that makes a bad link out of loopback, in
// user space (these kernels have no netem qdisc). Each direction of each
// connection gets a one-way delay with jitter (order kept, as TCP does), a
// bandwidth cap, and every --cut_every all connections are cut (both
// sockets shut down), as when a tether or radio link drops.
//
//   diverlink-impair --target=127.0.0.1:50051 --listen=127.0.0.1:0
//   --port_file=P
//       --latency_ms=100 --jitter_ms=30 --rate_kbit=2000 --cut_every_s=30

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <deque>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/time/clock.h"
#include "common/mutex.h"

ABSL_FLAG(std::string, target, "127.0.0.1:50051", "Where to forward to.");
ABSL_FLAG(std::string, listen, "127.0.0.1:0",
          "Loopback address to listen on (port 0: any free).");
ABSL_FLAG(std::string, port_file, "", "Write the listening port here.");
ABSL_FLAG(double, latency_ms, 100, "One-way delay, each direction.");
ABSL_FLAG(double, jitter_ms, 30, "Delay varies uniformly by +- this.");
ABSL_FLAG(double, rate_kbit, 2000, "Bandwidth cap per direction; 0: none.");
ABSL_FLAG(double, cut_every_s, 30,
          "Cut every connection this often; 0: never.");

namespace {

struct Chunk {
  absl::Time due;
  std::string bytes;
};

// One direction: reads `from` and writes `to` after the delay, at the cap.
class Pipe {
 public:
  Pipe(int from, int to, uint32_t seed) : from_(from), to_(to), random_(seed) {}

  void Run() {
    std::thread writer([this] { Write(); });
    char buffer[16384];
    absl::Time last_due = absl::InfinitePast();
    for (;;) {
      const ssize_t n = recv(from_, buffer, sizeof(buffer), 0);
      if (n <= 0) break;
      const double ms = absl::GetFlag(FLAGS_latency_ms) +
                        std::uniform_real_distribution<double>(
                            -absl::GetFlag(FLAGS_jitter_ms),
                            absl::GetFlag(FLAGS_jitter_ms))(random_);
      // Bytes keep their order: no chunk overtakes the one before it.
      last_due = std::max(last_due, absl::Now() + absl::Milliseconds(ms));
      diverlink::MutexLock lock(&mu_);
      chunks_.push_back(Chunk{last_due, std::string(buffer, n)});
    }
    {
      diverlink::MutexLock lock(&mu_);
      done_ = true;
    }
    writer.join();
    shutdown(to_, SHUT_WR);
  }

 private:
  void Write() {
    const double bytes_per_s = absl::GetFlag(FLAGS_rate_kbit) * 1000 / 8;
    absl::Time free_at = absl::Now();  // When the capped link is idle again.
    for (;;) {
      Chunk chunk;
      {
        diverlink::MutexLock lock(&mu_);
        auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
          return !chunks_.empty() || done_;
        };
        mu_.Await(ready);
        if (chunks_.empty()) return;
        chunk = std::move(chunks_.front());
        chunks_.pop_front();
      }
      absl::Time send_at = std::max(chunk.due, free_at);
      absl::SleepFor(send_at - absl::Now());
      if (bytes_per_s > 0) {
        free_at = std::max(free_at, absl::Now()) +
                  absl::Seconds(chunk.bytes.size() / bytes_per_s);
      }
      size_t sent = 0;
      while (sent < chunk.bytes.size()) {
        const ssize_t n = send(to_, chunk.bytes.data() + sent,
                               chunk.bytes.size() - sent, MSG_NOSIGNAL);
        if (n <= 0) return;
        sent += static_cast<size_t>(n);
      }
    }
  }

  const int from_;
  const int to_;
  std::mt19937 random_;
  diverlink::Mutex mu_;
  std::deque<Chunk> chunks_ ABSL_GUARDED_BY(mu_);
  bool done_ ABSL_GUARDED_BY(mu_) = false;
};

int ConnectTo(const std::string& target) {
  const size_t colon = target.rfind(':');
  int port = 0;
  if (colon == std::string::npos ||
      !absl::SimpleAtoi(target.substr(colon + 1), &port)) {
    return -1;
  }
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  if (inet_pton(AF_INET, target.substr(0, colon).c_str(), &addr.sin_addr) != 1)
    return -1;
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  const int listener = socket(AF_INET, SOCK_STREAM, 0);
  const int one = 1;
  setsockopt(listener, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const std::string listen_at = absl::GetFlag(FLAGS_listen);
  int listen_port = -1;
  if (listen_at.rfind("127.0.0.1:", 0) != 0 ||
      !absl::SimpleAtoi(listen_at.substr(10), &listen_port)) {
    std::fprintf(stderr, "diverlink-impair: --listen=127.0.0.1:PORT\n");
    return 2;
  }
  addr.sin_port = htons(static_cast<uint16_t>(listen_port));
  socklen_t len = sizeof(addr);
  if (bind(listener, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      listen(listener, 64) != 0 ||
      getsockname(listener, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    std::perror("diverlink-impair: listen");
    return 1;
  }
  if (!absl::GetFlag(FLAGS_port_file).empty()) {
    std::ofstream(absl::GetFlag(FLAGS_port_file))
        << ntohs(addr.sin_port) << "\n";
  }
  diverlink::Mutex live_mu;
  std::vector<int> live;  // Sockets of the connections now open.
  if (const double every = absl::GetFlag(FLAGS_cut_every_s); every > 0) {
    std::thread([&, every] {
      for (;;) {
        absl::SleepFor(absl::Seconds(every));
        diverlink::MutexLock lock(&live_mu);
        std::fprintf(stderr, "diverlink-impair: cutting %zu connections\n",
                     live.size() / 2);
        for (int fd : live) shutdown(fd, SHUT_RDWR);
      }
    }).detach();
  }
  for (uint32_t seed = 1;; ++seed) {
    const int client = accept(listener, nullptr, nullptr);
    if (client < 0) continue;
    const int server = ConnectTo(absl::GetFlag(FLAGS_target));
    if (server < 0) {
      close(client);
      continue;
    }
    setsockopt(client, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
    setsockopt(server, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
    {
      diverlink::MutexLock lock(&live_mu);
      live.push_back(client);
      live.push_back(server);
    }
    std::thread([&, client, server, seed] {
      Pipe up(client, server, seed), down(server, client, seed + 7919);
      std::thread back([&] { down.Run(); });
      up.Run();
      back.join();
      diverlink::MutexLock lock(&live_mu);
      live.erase(
          std::remove_if(live.begin(), live.end(),
                         [&](int fd) { return fd == client || fd == server; }),
          live.end());
      close(client);
      close(server);
    }).detach();
  }
}
