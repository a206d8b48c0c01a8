#include "deltamap/server/ui.h"

namespace deltamap::server {

bool IsUiPath(std::string_view path) { return path == "/ui" || path.substr(0, 4) == "/ui/"; }

const UiAsset* FindUiAsset(std::string_view path) {
  if (path == "/ui/") path = "/ui/index.html";
  for (const UiAsset& a : UiAssets()) {
    if (a.path == path) return &a;
  }
  return nullptr;
}

}  // namespace deltamap::server
