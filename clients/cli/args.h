// Flag parsing of the `deltamap` CLI, through CLI11 (Debian's libcli11-dev,
// only in args.cc): every subcommand has `--help`, which lists each of its
// options with what it does and its default.
#pragma once

#include <map>
#include <string>
#include <vector>

namespace deltamap::cli {

// What a subcommand was given: positional arguments in order, the options
// that take a value (only those given), and the flags given.
struct Args {
  std::vector<std::string> positional;
  std::map<std::string, std::string> values;
  std::map<std::string, bool> flags;
};

// Parses argv[start..] for `command` (e.g. "upload", "store ingest"), which
// takes the options with_value and the flags. `--help` prints the command's
// usage, its options with their help and defaults, and exits 0; an unknown
// option or a missing value prints one line and exits 1.
Args Parse(int argc, char** argv, int start, const std::string& command, const std::vector<std::string>& with_value,
           const std::vector<std::string>& flags);

}  // namespace deltamap::cli
