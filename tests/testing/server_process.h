// A real deltamapd process for client tests: started on 127.0.0.1:0 with a
// data directory under a temp dir, its port read from its "serving" log line,
// stopped with SIGTERM (and reaped) on destruction.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace deltamap::testing {

class ServerProcess {
 public:
  // binary: path to deltamapd; dir: an existing directory for data and log;
  // wrapper: a command that execs the rest (e.g. {"/usr/bin/prlimit", "--nofile=64"}).
  ServerProcess(const std::string& binary, const std::string& dir, std::vector<std::string> extra = {},
                std::vector<std::string> wrapper = {})
      : log_(dir + "/server.log") {
    std::vector<std::string> args = wrapper;
    for (const std::string& a :
         {binary, std::string("--data-dir"), dir + "/data", std::string("--listen"), std::string("127.0.0.1:0")}) {
      args.push_back(a);
    }
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    if (posix_spawn(&pid_, args[0].c_str(), &fa, nullptr, argv.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&fa);
    for (int i = 0; i < 600 && pid_ > 0 && port_ == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      if (waitpid(pid_, &status_, WNOHANG) == pid_) {  // it exited before serving
        pid_ = -1;
        break;
      }
      std::ifstream f(log_);
      std::stringstream ss;
      ss << f.rdbuf();
      const std::string text = ss.str();
      const std::string key = "\"listen\":\"127.0.0.1:";
      for (size_t p = text.find(key); p != std::string::npos; p = text.find(key, p + 1)) {
        const size_t line_end = text.find('\n', p);
        if (text.substr(p, line_end - p).find("\"msg\":\"serving\"") != std::string::npos) {
          port_ = std::atoi(text.c_str() + p + key.size());
          break;
        }
      }
    }
  }
  ~ServerProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int st = 0;
      waitpid(pid_, &st, 0);
    }
  }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Sends `sig`, waits for the process and returns its wait status (then
  // the destructor does nothing).
  int Stop(int sig = SIGTERM) {
    if (pid_ > 0) {
      kill(pid_, sig);
      waitpid(pid_, &status_, 0);
      pid_ = -1;
    }
    return status_;
  }
  pid_t pid() const { return pid_; }
  int port() const { return port_; }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(port_); }
  const std::string& log_path() const { return log_; }

 private:
  std::string log_;
  pid_t pid_ = -1;
  int port_ = 0;
  int status_ = 0;  // wait status once it has exited
};

}  // namespace deltamap::testing
