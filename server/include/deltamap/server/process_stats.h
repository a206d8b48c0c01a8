// The process's own resource use, read from /proc (Linux): what the
// Prometheus client libraries export as process_* metrics, which
// prometheus-cpp 1.0 does not.
#pragma once

#include <string>

namespace deltamap::server {

struct ProcessStats {
  bool ok = false;                // /proc/self/stat was read
  double cpu_seconds = 0;         // user + system
  double resident_bytes = 0;      // RSS
  double virtual_bytes = 0;       // address space
  double open_fds = 0;            // entries of /proc/self/fd
  double max_fds = 0;             // the soft limit of open files
  double start_time_seconds = 0;  // since the Unix epoch
};

// Reads them now; fields that cannot be read stay 0.
ProcessStats ReadProcessStats();

// The fields of a /proc/<pid>/stat line (after the ")" that ends the command
// name, which may hold spaces): utime, stime and starttime in clock ticks,
// vsize in bytes and rss in pages. False for a malformed line.
struct StatLine {
  double utime = 0, stime = 0, starttime = 0, vsize = 0, rss = 0;
};
bool ParseStatLine(const std::string& line, StatLine* out);

}  // namespace deltamap::server
