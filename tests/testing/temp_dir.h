// TempDir: a fresh directory under the system temp dir, removed with
// everything in it when the object goes out of scope. Every test that
// touches the file system gets its own; names carry the pid and a counter so
// parallel ctest runs never share one.
#pragma once

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <string>

namespace deltamap::testing {

class TempDir {
 public:
  explicit TempDir(const std::string& tag = "deltamap") {
    static std::atomic<int> n{0};
    path_ =
        std::filesystem::temp_directory_path() / (tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(n++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  // The directory itself, or `sub` inside it (not created).
  const std::filesystem::path& root() const { return path_; }
  std::string path(const std::string& sub = "db") const { return (path_ / sub).string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace deltamap::testing
