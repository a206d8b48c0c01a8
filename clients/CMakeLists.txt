# Client libraries and the `deltamap` CLI. Offline analysis commands link
# index/; `deltamap store` (offline store administration) links api/.
# `deltamap convert` decodes and resizes images with stb (Debian's libstb-dev,
# only in convert.cc).
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET GLOBAL stb)  # GLOBAL: tests/cli links it too
add_library(deltamap_clients STATIC src/files.cc src/offline.cc src/stress_files.cc src/convert.cc)
target_include_directories(deltamap_clients PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_clients PUBLIC deltamap_index PRIVATE PkgConfig::STB)

add_library(deltamap_clients_store STATIC src/store_commands.cc)
target_link_libraries(deltamap_clients_store PUBLIC deltamap_clients deltamap_api)

# Online commands: HTTP only (Beast client), plus the evaluation report's
# figures (cairo). Beast, nlohmann and cairo stay in these translation units.
find_package(Boost 1.74 REQUIRED)
find_package(nlohmann_json REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
add_library(deltamap_clients_online STATIC src/http_client.cc src/online.cc src/report.cc src/plots.cc)
target_link_libraries(deltamap_clients_online PUBLIC deltamap_clients deltamap_api_wire
                      PRIVATE Boost::headers nlohmann_json::nlohmann_json PkgConfig::CAIRO Threads::Threads)

# Flag parsing through CLI11 (Debian's libcli11-dev), in cli/args.cc only.
find_package(CLI11 2.1 CONFIG REQUIRED)
add_executable(deltamap cli/main.cc cli/args.cc)
target_link_libraries(deltamap PRIVATE deltamap_clients deltamap_clients_store deltamap_clients_online CLI11::CLI11)
