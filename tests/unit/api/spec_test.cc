// Every route in the router is in docs/openapi.yaml and the other way round.
#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <sstream>

#include "deltamap/api/rest.h"

namespace deltamap::api {
namespace {

std::set<std::string> SpecRoutes(const std::string& path) {
  std::ifstream in(path);
  std::set<std::string> out;
  std::string line, current;
  bool in_paths = false;
  while (std::getline(in, line)) {
    if (line == "paths:") {
      in_paths = true;
      continue;
    }
    if (!in_paths) continue;
    if (line.rfind("  /", 0) == 0 && line.back() == ':') {  // "  /v1/maps/{map}:"
      current = line.substr(2, line.size() - 3);
    } else if (line.rfind("    ", 0) == 0 && line.size() > 4 && line[4] != ' ') {
      const std::string key = line.substr(4, line.find(':') - 4);
      for (const char* m : {"get", "put", "post", "delete", "patch"}) {
        if (key == m) {
          std::string up = key;
          for (char& c : up) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
          out.insert(up + " " + current);
        }
      }
    }
  }
  return out;
}

TEST(SpecTest, RouterAndOpenApiListTheSameRoutes) {
  const std::set<std::string> spec = SpecRoutes(DELTAMAP_OPENAPI);
  ASSERT_FALSE(spec.empty()) << "could not read " << DELTAMAP_OPENAPI;
  std::set<std::string> router;
  for (const auto& [m, p] : RestApi::Routes()) router.insert(m + " " + p);
  for (const auto& r : router) EXPECT_TRUE(spec.count(r)) << r << " is served but not in docs/openapi.yaml";
  for (const auto& r : spec) EXPECT_TRUE(router.count(r)) << r << " is in docs/openapi.yaml but not served";
}

}  // namespace
}  // namespace deltamap::api
