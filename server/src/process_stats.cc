#include "deltamap/server/process_stats.h"

#include <dirent.h>
#include <unistd.h>

#include <fstream>
#include <sstream>
#include <vector>

namespace deltamap::server {

bool ParseStatLine(const std::string& line, StatLine* out) {
  const size_t close = line.rfind(')');
  if (close == std::string::npos) return false;
  std::istringstream in(line.substr(close + 1));
  std::vector<std::string> f;  // f[0] is field 3 (state) of proc(5)
  for (std::string w; in >> w;) f.push_back(w);
  if (f.size() < 22) return false;
  try {
    out->utime = std::stod(f[11]);      // field 14
    out->stime = std::stod(f[12]);      // field 15
    out->starttime = std::stod(f[19]);  // field 22
    out->vsize = std::stod(f[20]);      // field 23
    out->rss = std::stod(f[21]);        // field 24
  } catch (const std::exception&) {
    return false;
  }
  return true;
}

namespace {

double BootTimeSeconds() {
  std::ifstream in("/proc/stat");
  for (std::string key; in >> key;) {
    if (key == "btime") {
      double t = 0;
      in >> t;
      return t;
    }
    in.ignore(1 << 20, '\n');
  }
  return 0;
}

double OpenFds() {
  DIR* d = opendir("/proc/self/fd");
  if (!d) return 0;
  double n = 0;
  while (const dirent* e = readdir(d)) n += e->d_name[0] != '.';
  closedir(d);
  return n - 1;  // the directory stream's own descriptor
}

double MaxFds() {
  std::ifstream in("/proc/self/limits");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("Max open files", 0) == 0) {
      std::istringstream f(line.substr(14));
      std::string soft;
      f >> soft;
      try {
        return soft == "unlimited" ? 0 : std::stod(soft);
      } catch (const std::exception&) {
        return 0;
      }
    }
  }
  return 0;
}

}  // namespace

ProcessStats ReadProcessStats() {
  ProcessStats s;
  std::ifstream in("/proc/self/stat");
  std::string line;
  StatLine st;
  if (std::getline(in, line) && ParseStatLine(line, &st)) {
    const double tick = static_cast<double>(sysconf(_SC_CLK_TCK));
    s.ok = true;
    s.cpu_seconds = (st.utime + st.stime) / tick;
    s.virtual_bytes = st.vsize;
    s.resident_bytes = st.rss * static_cast<double>(sysconf(_SC_PAGESIZE));
    s.start_time_seconds = BootTimeSeconds() + st.starttime / tick;
  }
  s.open_fds = OpenFds();
  s.max_fds = MaxFds();
  return s;
}

}  // namespace deltamap::server
