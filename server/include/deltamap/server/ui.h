// The web console (server/ui: plain HTML, CSS and JavaScript, no build
// step), compiled into the binary and served under /ui. It calls the REST
// API of the same server with the key the user gives it.
#pragma once

#include <string_view>
#include <vector>

namespace deltamap::server {

struct UiAsset {
  std::string_view path;          // e.g. "/ui/app.js"
  std::string_view content_type;  // e.g. "text/javascript; charset=utf-8"
  std::string_view body;
};

// Every file of the console (generated from server/ui at build time).
const std::vector<UiAsset>& UiAssets();

// The file a GET of `path` serves: "/ui/" and "/ui/index.html" the page,
// "/ui/app.js" ...; null for any other path (then the API's 404).
const UiAsset* FindUiAsset(std::string_view path);

// True for the console's paths ("/ui" and below), which the server answers
// itself, before the API.
bool IsUiPath(std::string_view path);

}  // namespace deltamap::server
